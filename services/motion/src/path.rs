//! A path: every target checked with the solver before anything moves (an
//! unreachable one refuses the whole path, naming each), then one move per
//! target without returning to zero; a stopped move ends the path. The
//! report's figures: each point's error against its target and, for a
//! shape, against the shape's outline.

use paul_common::geometry::show3;
use paul_common::msg::{
    ErrorKind, ErrorStats, MoveEnd, MoveReport, MoveTarget, PathReport, PathRequest,
};

use crate::mover::{Failed, Mover};

/// Checks every target of `req`, then moves through them; `on_point` is
/// told each point's index before it moves.
pub async fn run(
    mover: &mut Mover,
    req: &PathRequest,
    mut on_point: impl FnMut(usize),
) -> Result<PathReport, Failed> {
    let targets = req.points();
    let mut unreachable = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        let ik = mover.solve(t, None, &req.steer).await?;
        if !ik.reachable {
            unreachable.push(format!(
                "target {} {}: nearest reachable {} (predicted error {:.1} mm)",
                i + 1,
                show3(t.position_mm),
                show3(ik.predicted.position_mm),
                ik.predicted_error_mm
            ));
        }
    }
    if !unreachable.is_empty() {
        return Err(Failed {
            kind: ErrorKind::Refused,
            detail: format!(
                "nothing was moved; unreachable targets:\n  {}",
                unreachable.join("\n  ")
            ),
        });
    }
    let mut moves = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        on_point(i);
        let r = mover.move_to(*t, &req.steer, false).await?;
        let stop = matches!(r.end, MoveEnd::Stopped(_));
        moves.push(r);
        if stop {
            break;
        }
    }
    Ok(report(req, &targets, moves))
}

/// The path's figures from its moves.
pub fn report(req: &PathRequest, targets: &[MoveTarget], moves: Vec<MoveReport>) -> PathReport {
    let reached: Vec<_> = moves.iter().filter_map(|r| r.last()).collect();
    let errors: Vec<f64> = reached.iter().map(|s| s.error_mm).collect();
    let outline_mm = req.shape.as_ref().map(|shape| {
        let d: Vec<f64> = reached
            .iter()
            .map(|s| shape.outline_distance_mm(s.reached.position_mm))
            .collect();
        ErrorStats::of(&d)
    });
    PathReport {
        targets: targets.len(),
        error_mm: (!errors.is_empty()).then(|| ErrorStats::of(&errors)),
        outline_mm,
        shape: req.shape.clone(),
        moves,
    }
}
