//! `ik-plane`: the paper's inverse-kinematics experiments 1 and 2. Points on
//! a horizontal plane below the arm, reached with the tip held parallel to
//! the plane (the rest orientation) and without that constraint; each point
//! from zero, open loop (the solver's times as they are), then closed loop
//! (corrected from the measured error, a few steps). The paper: every error
//! below 7 mm held parallel, about 20 mm free, 10.78 mm mean over its IK tests.

use paul_common::geometry::show3;
use paul_common::msg::{MoveEnd, MoveReport, MoveRequest, MoveTarget, Steering, Vec3};

use super::{paper, progress, spread, stats, Context, During, ExperimentError};
use crate::report::Markdown;
use paul_common::motion::Motion;

/// Which orientation constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Condition {
    /// The tip held parallel to the plane (the paper's experiment 1).
    Parallel,
    /// Position only (experiment 2).
    Free,
    Both,
}

/// Options of `ik-plane`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Points per condition.
    #[arg(long, default_value_t = 8)]
    pub points: usize,
    /// Height of the plane above the tip's rest position, mm.
    #[arg(long, default_value_t = 10.0)]
    pub above_rest_mm: f64,
    /// Largest distance of a point from the rest position, mm.
    #[arg(long, default_value_t = 120.0)]
    pub radius_mm: f64,
    /// Spacing of the grid the points are chosen from, mm.
    #[arg(long, default_value_t = 20.0)]
    pub grid_mm: f64,
    /// `parallel` (the tip held parallel to the plane, the paper's experiment 1), `free` (position only, experiment 2) or `both`.
    #[arg(long, value_enum, default_value = "both")]
    pub condition: Condition,
    /// Open loop only (no corrections).
    #[arg(long)]
    pub open_loop_only: bool,
}

/// One condition's moves.
pub struct Run {
    pub name: &'static str,
    pub reports: Vec<MoveReport>,
}

impl Run {
    fn open_errors(&self) -> Vec<f64> {
        self.reports
            .iter()
            .filter_map(|r| r.open_loop().map(|s| s.error_mm))
            .collect()
    }
    /// Moves the closed loop finished (not stopped by a missing pose).
    fn finished(&self) -> impl Iterator<Item = &MoveReport> {
        self.reports
            .iter()
            .filter(|r| !matches!(r.end, MoveEnd::Stopped(_)) && !r.steps.is_empty())
    }
    fn closed_errors(&self) -> Vec<f64> {
        self.finished()
            .filter_map(|r| r.last().map(|s| s.error_mm))
            .collect()
    }
    fn mean_corrections(&self) -> f64 {
        let n = self.finished().count();
        self.finished().map(MoveReport::corrections).sum::<usize>() as f64 / n.max(1) as f64
    }
    fn stopped(&self) -> Vec<String> {
        self.reports
            .iter()
            .filter_map(|r| match &r.end {
                MoveEnd::Stopped(why) => Some(format!("{} ({why})", show3(r.target.position_mm))),
                _ => None,
            })
            .collect()
    }
}

/// The grid of the plane within `radius` of `centre`, nearest first.
pub fn plane_grid(centre: Vec3, z: f64, radius: f64, spacing: f64) -> Vec<Vec3> {
    let n = (radius / spacing).floor() as i64;
    let mut out = Vec::new();
    for i in -n..=n {
        for j in -n..=n {
            let (dx, dy) = (i as f64 * spacing, j as f64 * spacing);
            if dx.hypot(dy) <= radius + 1e-9 {
                out.push([centre[0] + dx, centre[1] + dy, z]);
            }
        }
    }
    out.sort_by(|a, b| {
        let da = (a[0] - centre[0]).hypot(a[1] - centre[1]);
        let db = (b[0] - centre[0]).hypot(b[1] - centre[1]);
        da.total_cmp(&db)
    });
    out
}

/// A point is kept when the solver reaches it within this, mm...
const CHOSEN_WITHIN_MM: f64 = 0.5;
/// ...with every time below this share of `t_max_ms` (room for corrections).
const CHOSEN_TIME_SHARE: f64 = 0.9;

/// Points of the plane the solver reaches with `euler` (held parallel),
/// inside the workspace rather than on its edge, spread over that area.
async fn choose_points(
    mover: &Motion,
    grid: &[Vec3],
    euler: Option<Vec3>,
    n: usize,
    t_max_ms: f64,
    opts: &Steering,
) -> Result<Vec<Vec3>, ExperimentError> {
    let bar = progress(grid.len() as u64, "choosing reachable points");
    let mut reachable = Vec::new();
    for p in grid {
        let target = MoveTarget {
            position_mm: *p,
            euler_zyx_deg: euler,
        };
        let ik = mover
            .solve(&target, *p, None, opts)
            .await
            .during_with(|| format!("solving for {} mm", show3(*p)))?;
        let inside = ik
            .times_ms
            .iter()
            .all(|&t| t <= CHOSEN_TIME_SHARE * t_max_ms);
        if ik.reachable && ik.predicted_error_mm <= CHOSEN_WITHIN_MM && inside {
            reachable.push(*p);
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(spread(&reachable, n))
}

/// Runs `ik-plane`.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    let mut mover = super::rig::open_rig(ctx, "ik-plane").await?;
    let mut opts = ctx.steer.steering();
    opts.closed_loop = !a.open_loop_only;
    mover.empty().await.during("venting to zero")?;
    // The rest pose as the model has it (the cameras may not see every
    // sphere apart when the arm hangs straight).
    let zero = vec![0.0; mover.current().len()];
    let rest = mover
        .predict(&zero, paul_common::msg::Method::Default)
        .await
        .during("asking the solver for the rest pose")?;
    let z = rest.position_mm[2] + a.above_rest_mm;
    let grid = plane_grid(rest.position_mm, z, a.radius_mm, a.grid_mm);
    let parallel = Some(rest.euler_zyx_deg);
    let t_max = ctx.cfg.rig.rig.t_max_ms;
    let points = choose_points(&mover, &grid, parallel, a.points, t_max, &opts).await?;
    if points.is_empty() {
        return Err(ExperimentError::Options(format!(
            "no point of the plane z = {z:.1} mm within {} mm of the rest position is reachable \
             with the tip parallel: try a smaller --above-rest-mm or a larger --radius-mm",
            a.radius_mm
        )));
    }
    let conditions: Vec<(&'static str, Option<Vec3>)> = match a.condition {
        Condition::Parallel => vec![("parallel", parallel)],
        Condition::Free => vec![("free", None)],
        Condition::Both => vec![("parallel", parallel), ("free", None)],
    };
    let mut runs = Vec::new();
    for (name, euler) in conditions {
        let bar = progress(points.len() as u64, &format!("ik-plane, {name}"));
        let mut reports = Vec::new();
        for p in &points {
            let target = MoveTarget {
                position_mm: *p,
                euler_zyx_deg: euler,
            };
            let r = mover
                .move_to(&MoveRequest::new(target, opts))
                .await
                .during_with(|| format!("moving to {} mm", show3(*p)))?;
            let mut stop = false;
            if let MoveEnd::Stopped(why) = &r.end {
                bar.println(format!("point {}: stopped: {why}", show3(*p)));
                stop = r.stopped_by.is_some_and(|k| k.ends_a_run());
            }
            reports.push(r);
            bar.inc(1);
            if stop {
                break;
            }
        }
        bar.finish_and_clear();
        runs.push(Run { name, reports });
    }
    let _ = mover.empty().await;
    write_report(ctx, z, &points, &runs, !a.open_loop_only)
}

fn row(label: &str, e: &[f64], corrections: Option<f64>) -> Vec<String> {
    let s = stats(e);
    vec![
        label.to_string(),
        s.count.to_string(),
        format!("{:.2}", s.mean),
        format!("{:.2}", s.median),
        format!("{:.2}", s.max),
        corrections.map_or("-".into(), |c| format!("{c:.1}")),
    ]
}

/// The figures, plots, CSV and `report.md`; returns the console summary.
fn write_report(
    ctx: &Context<'_>,
    z: f64,
    points: &[Vec3],
    runs: &[Run],
    closed: bool,
) -> Result<String, ExperimentError> {
    let report = &ctx.report;
    let header = [
        "points",
        "n",
        "mean mm",
        "median mm",
        "max mm",
        "corrections",
    ];
    let mut table = Vec::new();
    let mut boxes = Vec::new();
    let mut csv = Vec::new();
    let mut md = Markdown::default();
    md.heading(1, "Inverse kinematics on a horizontal plane (ik-plane)");
    md.paragraph(&format!(
        "{} points on the plane z = {z:.1} mm (below the arm's base), chosen among the grid \
         points the solver says are reachable with the tip parallel to the plane. Each point \
         from zero: open loop is the solver's first answer; closed loop corrects it from the \
         measured error (at most {} steps, tolerance {} mm). Poses from {}.",
        points.len(),
        ctx.steer.max_steps,
        ctx.steer.tol_mm,
        super::rig::pose_source_text(ctx)
    ));
    for run in runs {
        let (open, closed_e) = (run.open_errors(), run.closed_errors());
        table.push(row(&format!("{} open loop", run.name), &open, None));
        boxes.push((format!("{} open", run.name), open.clone()));
        if closed {
            table.push(row(
                &format!("{} closed loop", run.name),
                &closed_e,
                Some(run.mean_corrections()),
            ));
            boxes.push((format!("{} closed", run.name), closed_e.clone()));
        }
        let reached: Vec<(String, Vec<Vec3>)> = vec![
            (
                "open loop".into(),
                run.reports
                    .iter()
                    .filter_map(|r| r.open_loop().map(|s| s.reached.position_mm))
                    .collect(),
            ),
            (
                "closed loop".into(),
                run.reports
                    .iter()
                    .filter_map(|r| r.last().map(|s| s.reached.position_mm))
                    .collect(),
            ),
        ];
        let file = format!("targets-{}.png", run.name);
        report.targets_reached(
            &file,
            &format!("ik-plane ({}): targets and reached, top view", run.name),
            points,
            &reached[..if closed { 2 } else { 1 }],
        )?;
        md.image(&format!("{} targets", run.name), &file);
        for r in &run.reports {
            let t = r.target.position_mm;
            for (k, s) in r.steps.iter().enumerate() {
                let mut v = vec![t[0], t[1], t[2], k as f64];
                v.extend(s.reached.position_mm);
                v.push(s.error_mm);
                v.push(s.error_deg.unwrap_or(f64::NAN));
                v.extend(&s.times_ms);
                csv.push((run.name, v));
            }
        }
    }
    report.box_plot(
        "errors.png",
        "ik-plane: position error",
        "error (mm)",
        &boxes,
    )?;
    let mut csv_header = vec![
        "condition",
        "target_x",
        "target_y",
        "target_z",
        "step",
        "x",
        "y",
        "z",
        "error_mm",
        "error_deg",
    ];
    let times: Vec<String> = (0..9).map(|c| format!("t{c}_ms")).collect();
    csv_header.extend(times.iter().map(String::as_str));
    let rows: Vec<Vec<String>> = csv
        .iter()
        .map(|(name, v)| {
            std::iter::once(name.to_string())
                .chain(v.iter().map(|x| format!("{x}")))
                .collect()
        })
        .collect();
    report.csv_text("steps.csv", &csv_header, &rows)?;
    let moves: Vec<(&str, &MoveReport)> = runs
        .iter()
        .flat_map(|r| r.reports.iter().map(move |m| (r.name, m)))
        .collect();
    report.json("moves.json", &moves)?;
    md.heading(2, "Results");
    md.table(&header, &table);
    for run in runs {
        let stopped = run.stopped();
        if !stopped.is_empty() {
            md.paragraph(&format!(
                "{}: {} of {} points stopped before the closed loop finished, left out of its \
                 row (their open-loop landing, when measured, is in the open-loop row): {}.",
                run.name,
                stopped.len(),
                run.reports.len(),
                stopped.join("; ")
            ));
        }
    }
    md.paragraph(&format!(
        "The paper (section 5.3): with the tip held parallel every point within {} mm; without \
         the constraint about {} mm; its inverse model's mean error {} mm (median {} mm).",
        paper::IK_PLANE_PARALLEL_MAX_MM,
        paper::IK_PLANE_FREE_MM,
        paper::IK_MEAN_MM,
        paper::IK_MEDIAN_MM
    ));
    md.image("errors", "errors.png");
    md.paragraph(
        "Every step of every move, with its times: `steps.csv`; the moves as `paulctl move --json` \
         prints them (with the stamp of each measured pose): `moves.json`.",
    );
    report.markdown(&md)?;
    let mut out = String::from("ik-plane:\n");
    out += &format!(
        "  {:<22} {:>3} {:>8} {:>10} {:>7} {:>12}\n",
        header[0], header[1], header[2], header[3], header[4], header[5]
    );
    for r in &table {
        out += &format!(
            "  {:<22} {:>3} {:>8} {:>10} {:>7} {:>12}\n",
            r[0], r[1], r[2], r[3], r[4], r[5]
        );
    }
    out += &format!(
        "  paper: parallel < {} mm, free ~{} mm, IK mean {} mm\n",
        paper::IK_PLANE_PARALLEL_MAX_MM,
        paper::IK_PLANE_FREE_MM,
        paper::IK_MEAN_MM
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_grid_is_a_disc_nearest_first() {
        let g = plane_grid([10.0, 0.0, -390.0], -380.0, 20.0, 10.0);
        assert_eq!(g.len(), 13); // (0,0), 4 at 10, 4 at 14.1, 4 at 20
        assert_eq!(g[0], [10.0, 0.0, -380.0]);
        assert!(g.iter().all(|p| p[2] == -380.0));
        assert!(g.iter().all(|p| (p[0] - 10.0).hypot(p[1]) <= 20.0 + 1e-9));
    }
}
