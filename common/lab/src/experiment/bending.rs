//! `paulctl experiment bending`: the bending angle of one segment against
//! its inflation time (paper §5, "Bending Experiments").
//!
//! The paper inflates one bladder continuously in 100 ms intervals and
//! measures the bend after each, first on a lone segment, then with one and
//! two more segments hung below it. On our three-segment rig the knob is the
//! tested segment: segment `k` (0 at the base) has `segments − 1 − k`
//! segments below it, and the segments above it stay straight. For each
//! tested segment: vent (the rest pose), then `Inflate { channel, ms: step }`
//! again and again up to `t_max_ms` (never past the safety budget), the
//! settled pose measured after each. The bend is the tilt of the beacon's
//! frame from its rest orientation (the angle between the two z axes, the
//! beacon plane's normal); the paper's formula
//! `φ = atan(√((x−x0)²+(y−y0)²) / |z − z_base|)` is written beside it, with
//! `z_base` the height of the tested segment's base. `--from-zero` measures
//! each point from a vented arm with one inflation of its whole time instead
//! (each valve opening loses some air to the flow's rise, so ten 100 ms
//! openings bend less than one of 1000 ms).

use nalgebra::Vector3;
use paul_common::geometry::quat_from_wxyz;
use paul_common::msg::{Pose, QuatWxyz, ValveCommand, Vec3};
use paul_common::LoadedConfig;

use super::rig::{open_rig, pose_source_text};
use super::{paper, progress, Context, During, ExperimentError};
use crate::report::{Markdown, Series};
use paul_common::motion::{Motion, StepError};

/// Options of this experiment.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Inflation step, ms (the paper: 100 ms intervals).
    #[arg(long = "step-ms", default_value_t = 100.0)]
    pub step_ms: f64,
    /// Total inflation to reach, ms (default: the rig's `rig.t_max_ms`);
    /// never past the safety budget `safety.budget_ms`.
    #[arg(long = "max-ms")]
    pub max_ms: Option<f64>,
    /// Which bladder of the tested segment is inflated (0, 1, 2).
    #[arg(long, default_value_t = 0)]
    pub bladder: usize,
    /// Segments to test, 0 at the base (repeatable; default: every segment).
    #[arg(long = "segment")]
    pub segments: Vec<usize>,
    /// Vent before each point and inflate its whole time at once, instead
    /// of one step after another (each valve opening loses some air to the
    /// flow's rise, so the two protocols differ).
    #[arg(long)]
    pub from_zero: bool,
}

/// Tilt of orientation `q` from `rest`: the angle between the two frames'
/// z axes, degrees.
pub fn tilt_deg(rest: QuatWxyz, q: QuatWxyz) -> f64 {
    let a = quat_from_wxyz(rest) * Vector3::z();
    let b = quat_from_wxyz(q) * Vector3::z();
    a.angle(&b).to_degrees()
}

/// The paper's bending angle: `atan(r / |z − z_base|)` with `r` the tip's
/// horizontal displacement from its rest position, degrees.
pub fn paper_angle_deg(rest: Vec3, p: Vec3, base_z_mm: f64) -> f64 {
    let r = (p[0] - rest[0]).hypot(p[1] - rest[1]);
    r.atan2((p[2] - base_z_mm).abs()).to_degrees()
}

/// The height of segment `k`'s base in the rig frame (origin at the arm's
/// base, arm toward −z): from the simulated geometry when the rig file has
/// it, else the rest tip height shared evenly among the segments.
pub fn base_z_mm(cfg: &LoadedConfig, k: usize, rest_z_mm: f64) -> f64 {
    match &cfg.rig.sim {
        Some(s) => -(k as f64) * (s.segment_length_mm + s.connector_length_mm),
        None => rest_z_mm * k as f64 / cfg.rig.arm.segments.max(1) as f64,
    }
}

/// The cumulative inflation times of the steps: `step, 2·step, …` up to
/// `limit` (a last partial step is dropped); none for a step under 1 ms
/// (the bench runs whole milliseconds) or a limit that is not positive.
pub fn step_totals(step_ms: f64, limit_ms: f64) -> Vec<f64> {
    let valid = step_ms >= 1.0 && limit_ms.is_finite() && limit_ms > 0.0;
    if !valid {
        return Vec::new();
    }
    (1..)
        .map(|i| i as f64 * step_ms)
        .take_while(|t| *t <= limit_ms + 1e-9)
        .collect()
}

/// One measured point of a curve.
#[derive(Debug, Clone)]
struct Point {
    total_ms: f64,
    tilt_deg: f64,
    paper_deg: f64,
    pose: Pose,
}

/// One tested segment.
struct Curve {
    segment: usize,
    below: usize,
    points: Vec<Point>,
    /// Why the curve ended before the last step, if it did.
    ended: Option<StepError>,
    /// Why the first attempt ended early, when the curve was measured again.
    retried: Option<StepError>,
}

impl Curve {
    fn label(&self) -> String {
        let s = if self.below == 1 { "" } else { "s" };
        format!("{} segment{s} below (segment {})", self.below, self.segment)
    }
    fn max_deg(&self) -> f64 {
        self.points
            .iter()
            .map(|p| p.tilt_deg)
            .fold(f64::NAN, f64::max)
    }
}

/// Runs the experiment; returns the console summary.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    let arm = &ctx.cfg.rig.arm;
    let segments = if a.segments.is_empty() {
        (0..arm.segments).rev().collect()
    } else {
        a.segments.clone()
    };
    if let Some(&k) = segments.iter().find(|&&k| k >= arm.segments) {
        return Err(ExperimentError::Options(format!(
            "--segment {k}: the rig has segments 0..{} ([arm] segments)",
            arm.segments - 1
        )));
    }
    if a.bladder >= arm.bladders_per_segment {
        return Err(ExperimentError::Options(format!(
            "--bladder {}: a segment has bladders 0..{} ([arm] bladders_per_segment)",
            a.bladder,
            arm.bladders_per_segment - 1
        )));
    }
    let t_max = a.max_ms.unwrap_or(ctx.cfg.rig.rig.t_max_ms);
    let budget = ctx.cfg.rig.safety.budget_ms;
    let limit = t_max.min(budget);
    let totals = step_totals(a.step_ms, limit);
    if totals.is_empty() {
        return Err(ExperimentError::Options(format!(
            "no step fits: --step-ms {} up to {limit} ms (t_max {t_max} ms, budget {budget} ms)",
            a.step_ms
        )));
    }

    let mut mover = open_rig(ctx, "bending").await?;
    let bar = progress((segments.len() * totals.len()) as u64, "bending");
    let mut curves = Vec::new();
    let mut failure = None;
    for (i, &k) in segments.iter().enumerate() {
        let mut curve = Curve {
            segment: k,
            below: arm.segments - 1 - k,
            points: Vec::new(),
            ended: None,
            retried: None,
        };
        // A curve cut short (the bench latched, the beacon lost, ...) is
        // measured once more from the start; a refused step is not retried.
        for attempt in 0..2 {
            let channel = k * arm.bladders_per_segment + a.bladder;
            bar.set_position((i * totals.len()) as u64);
            let (points, ended) =
                measure_curve(&mut mover, a, ctx, (k, channel), &totals, &bar).await;
            curve.points = points;
            curve.ended = ended;
            let retry = match &curve.ended {
                Some(why) => attempt == 0 && !why.ends_run && !why.refused(),
                None => false,
            };
            if !retry {
                break;
            }
            curve.retried = curve.ended.take();
        }
        // Ctrl-C or a silent service ends the run.
        let stop = curve.ended.as_ref().is_some_and(|why| why.ends_run);
        if stop {
            failure = curve.ended.as_ref().map(ToString::to_string);
        }
        curves.push(curve);
        if stop {
            break;
        }
    }
    bar.finish_and_clear();
    let vented = mover.empty().await;

    let summary = write_report(
        a,
        ctx,
        &curves,
        channel_note(a, arm.bladders_per_segment),
        failure.as_deref(),
    )?;
    if let Some(why) = failure {
        return Err(ExperimentError::Rig(format!(
            "bending stopped: {why}; the partial report is in {}",
            ctx.report.dir().display()
        )));
    }
    vented.during("venting at the end")?;
    Ok(summary)
}

/// One curve of segment `k` through `channel`: vent (the rest pose), then
/// the steps; the points measured and why the curve ended early, if it did.
async fn measure_curve(
    mover: &mut Motion,
    a: &Args,
    ctx: &Context<'_>,
    (k, channel): (usize, usize),
    totals: &[f64],
    bar: &indicatif::ProgressBar,
) -> (Vec<Point>, Option<StepError>) {
    let rest = match mover.vent().await {
        Ok(p) => p,
        Err(why) => {
            return (
                Vec::new(),
                Some(why.during(format!("venting before segment {k}"))),
            )
        }
    };
    let base = base_z_mm(ctx.cfg, k, rest.position_mm[2]);
    let mut points = vec![Point {
        total_ms: 0.0,
        tilt_deg: 0.0,
        paper_deg: 0.0,
        pose: rest,
    }];
    let mut done = 0.0;
    for &total in totals {
        if a.from_zero {
            if let Err(why) = mover.empty().await {
                return (
                    points,
                    Some(why.during(format!("venting before {total} ms"))),
                );
            }
            done = 0.0;
        }
        // the air of the steps before must still be there (a latched bench vents)
        if done > 0.0 {
            if let Some(why) = mover.held().await.err() {
                return (
                    points,
                    Some(why.during(format!("before the step to {total} ms"))),
                );
            }
        }
        let ms = (total - done).round();
        if let Err(why) = mover.command(&ValveCommand::Inflate { channel, ms }).await {
            let why = why.during(format!("inflating channel {channel} to {total} ms"));
            return (points, Some(why));
        }
        done = total;
        // The motion service checks that the bench held the air meanwhile.
        let measured = mover.measure().await;
        match measured {
            Ok(pose) => points.push(Point {
                total_ms: total,
                tilt_deg: tilt_deg(rest.quaternion_wxyz, pose.quaternion_wxyz),
                paper_deg: paper_angle_deg(rest.position_mm, pose.position_mm, base),
                pose,
            }),
            Err(why) => return (points, Some(why.during(format!("measuring at {total} ms")))),
        }
        bar.inc(1);
    }
    (points, None)
}

fn channel_note(a: &Args, bladders: usize) -> String {
    format!(
        "bladder {} of each segment (channel {} × segment + {})",
        a.bladder, bladders, a.bladder
    )
}

fn write_report(
    a: &Args,
    ctx: &Context<'_>,
    curves: &[Curve],
    channel: String,
    failure: Option<&str>,
) -> Result<String, ExperimentError> {
    let series: Vec<Series> = curves
        .iter()
        .map(|c| {
            Series::new(
                c.label(),
                c.points.iter().map(|p| (p.total_ms, p.tilt_deg)).collect(),
            )
        })
        .collect();
    ctx.report.lines(
        "bending.png",
        "Bending of one segment against inflation time",
        "inflation time (ms)",
        "bending angle (deg)",
        &series,
    )?;
    let rows: Vec<Vec<f64>> = curves
        .iter()
        .flat_map(|c| {
            c.points.iter().map(move |p| {
                let mut r = vec![
                    c.segment as f64,
                    c.below as f64,
                    p.total_ms,
                    p.tilt_deg,
                    p.paper_deg,
                ];
                r.extend(p.pose.position_mm);
                r.extend(p.pose.quaternion_wxyz);
                r
            })
        })
        .collect();
    ctx.report.csv(
        "bending.csv",
        &[
            "segment",
            "segments_below",
            "inflation_ms",
            "tilt_deg",
            "paper_formula_deg",
            "x_mm",
            "y_mm",
            "z_mm",
            "qw",
            "qx",
            "qy",
            "qz",
        ],
        &rows,
    )?;

    let protocol = if a.from_zero {
        "Protocol --from-zero: before each point the arm is vented and the bladder inflated \
         for the point's whole time in one opening."
    } else {
        "Each curve starts from the vented rest pose and the bladder is inflated step after \
         step, not vented between steps, as the paper did (each valve opening loses a little \
         air to the flow's rise, so one long inflation bends further: `--from-zero` measures \
         that way)."
    };
    let pose_source = pose_source_text(ctx);
    let mut table = Vec::new();
    let mut summary = String::new();
    for c in curves {
        let last = c.points.last();
        let paper_max = c
            .points
            .iter()
            .map(|p| p.paper_deg)
            .fold(f64::NAN, f64::max);
        table.push(vec![
            c.below.to_string(),
            c.segment.to_string(),
            format!("{:.0}", last.map_or(0.0, |p| p.total_ms)),
            format!("{:.1}", c.max_deg()),
            format!("{paper_max:.1}"),
            format!("{:.0}", paper::BENDING_MAX_DEG),
        ]);
        summary += &format!(
            "bending, {}: max {:.1} deg at {:.0} ms{} (paper: up to {:.0} deg)\n",
            c.label(),
            c.max_deg(),
            last.map_or(0.0, |p| p.total_ms),
            if a.from_zero {
                ", from zero"
            } else {
                ", stepwise"
            },
            paper::BENDING_MAX_DEG
        );
        if let Some(why) = &c.ended {
            summary += &format!("bending, segment {}: ended early: {why}\n", c.segment);
        }
    }
    // only the curves that reached the last step are compared
    let maxima: Vec<f64> = curves
        .iter()
        .filter(|c| c.ended.is_none())
        .map(Curve::max_deg)
        .filter(|m| m.is_finite())
        .collect();
    let spread = if maxima.len() > 1 {
        let hi = maxima.iter().copied().fold(f64::MIN, f64::max);
        let lo = maxima.iter().copied().fold(f64::MAX, f64::min);
        summary += &format!(
            "bending: the maxima of the complete curves differ by {:.1} deg \
             (paper: adding segments barely changes it)\n",
            hi - lo
        );
        format!(
            "Among the complete curves the maximum bends span {lo:.1}–{hi:.1}°: {:.1}°, {:.0} % \
             of the largest.",
            hi - lo,
            100.0 * (hi - lo) / hi
        )
    } else {
        String::new()
    };

    let mut md = Markdown::new();
    md.heading(1, "Bending of one segment against inflation time")
        .paragraph(&format!(
        "The paper (§5, Bending Experiments) inflates one bladder continuously in 100 ms intervals \
         and measures the bend after each; one segment bends up to {:.0}° and adding one or two \
         segments below it barely changes that.",
        paper::BENDING_MAX_DEG
    ));
    md.paragraph(&format!(
        "How the knob was realised: the number of segments was not changed. On this {}-segment \
         rig each segment was tested in turn; segment k (0 at the base) has {} − k segments below \
         it and the segments above it stay straight, so testing segments {} gives the curves for \
         {} segments below. Inflated: {channel}, in {} ms steps up to {:.0} ms in all (the \
         rig's t_max_ms {:.0} unless --max-ms says otherwise, never past the {:.0} ms-eq budget); \
         {protocol} Poses from {pose_source}, the settled pose after each step.",
        ctx.cfg.rig.arm.segments,
        ctx.cfg.rig.arm.segments - 1,
        curves
            .iter()
            .map(|c| c.segment.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        curves
            .iter()
            .map(|c| c.below.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        a.step_ms,
        a.max_ms
            .unwrap_or(ctx.cfg.rig.rig.t_max_ms)
            .min(ctx.cfg.rig.safety.budget_ms),
        ctx.cfg.rig.rig.t_max_ms,
        ctx.cfg.rig.safety.budget_ms,
    ));
    md.paragraph(
        "Bending angle: the tilt of the beacon's frame from its rest orientation (the angle \
         between the two z axes, the normal of the beacon's sphere plane). The paper's formula \
         atan(√((x−x0)²+(y−y0)²)/|z|) is given beside it, with z measured from the tested \
         segment's base: it is the direction of the line from that base to the tip, not the \
         tip's own tilt (the chord of a constant-curvature arc turns half as far as its end), \
         so it reads lower. Both are taken at the tip, as the paper measured PAUL's end: with \
         segments below, the tilt also holds what they sag back toward the vertical under \
         their own weight.",
    );
    md.image("bending angle against inflation time", "bending.png");
    md.table(
        &[
            "segments below",
            "tested segment",
            "last step (ms)",
            "max tilt (deg)",
            "max, paper's formula (deg)",
            "paper (deg)",
        ],
        &table,
    );
    if !spread.is_empty() {
        md.paragraph(&spread);
    }
    for c in curves {
        if let Some(why) = &c.retried {
            md.paragraph(&format!(
                "Segment {}'s first attempt ended early ({why}); the curve shown is the second.",
                c.segment
            ));
        }
        if let Some(why) = &c.ended {
            md.paragraph(&format!("Segment {} ended early: {why}.", c.segment));
        }
    }
    if let Some(why) = failure {
        md.paragraph(&format!("The run stopped early: {why}."));
    }
    md.paragraph("Raw numbers: `bending.csv` (every step of every curve).");
    ctx.report.markdown(&md)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::geometry::{quat_from_euler_zyx_deg, quat_wxyz};

    #[test]
    fn tilt_is_the_angle_between_z_axes() {
        let rest = quat_wxyz(&quat_from_euler_zyx_deg([0.0, 0.0, 0.0]));
        let pitched = quat_wxyz(&quat_from_euler_zyx_deg([0.0, 30.0, 0.0]));
        assert!((tilt_deg(rest, pitched) - 30.0).abs() < 1e-9);
        // a turn about z alone does not bend
        let yawed = quat_wxyz(&quat_from_euler_zyx_deg([50.0, 0.0, 0.0]));
        assert!(tilt_deg(rest, yawed).abs() < 1e-9);
        // from a tilted rest: the tilt is relative to it
        let r = quat_wxyz(&quat_from_euler_zyx_deg([0.0, 0.0, 10.0]));
        let q = quat_wxyz(&quat_from_euler_zyx_deg([0.0, 0.0, 35.0]));
        assert!((tilt_deg(r, q) - 25.0).abs() < 1e-9);
    }

    #[test]
    fn paper_formula_with_known_numbers() {
        // 100 mm across at 100 mm below the base: 45 degrees
        let d = paper_angle_deg([0.0, 0.0, -390.0], [60.0, 80.0, -100.0], 0.0);
        assert!((d - 45.0).abs() < 1e-9);
        // from the base of a lower segment
        let d = paper_angle_deg([0.0, 0.0, -390.0], [0.0, 30.0, -270.0], -240.0);
        assert!((d - 45.0).abs() < 1e-9);
        assert_eq!(
            paper_angle_deg([1.0, 2.0, -3.0], [1.0, 2.0, -3.0], 0.0),
            0.0
        );
    }

    #[test]
    fn steps_stop_at_the_limit() {
        assert_eq!(step_totals(100.0, 1000.0).len(), 10);
        assert_eq!(step_totals(100.0, 1000.0).last(), Some(&1000.0));
        assert_eq!(step_totals(300.0, 1000.0), vec![300.0, 600.0, 900.0]);
        assert!(step_totals(0.0, 1000.0).is_empty());
        assert!(step_totals(0.5, 1000.0).is_empty());
        assert!(step_totals(100.0, f64::INFINITY).is_empty());
        assert!(step_totals(100.0, 50.0).is_empty());
    }
}
