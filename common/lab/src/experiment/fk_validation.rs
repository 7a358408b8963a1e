//! `paulctl experiment fk-validation`: the forward model against the rig
//! (paper §5, "Performance of the Table-Based Models").
//!
//! Random time vectors under the paper's rules (below `t_max_ms`, at most
//! two bladders of a segment), each from zero: vent, set, the settled tip
//! measured, against the solver's forward kinematics for both methods (the
//! paper's three-neighbour table and the project's default model). The
//! paper's figure on 40 points: mean 4.27, median 2.72, std 1.99 mm.

use paul_common::geometry::distance_mm;
use paul_common::msg::{ErrorStats, Method, Vec3};
use paul_rig::times::{times_for, TimeRules};

use super::rig::{open_rig, pose_source_text};
use super::{paper, progress, stats, Context, During, ExperimentError};
use crate::report::Markdown;

/// The two methods, in report order.
const METHODS: [(Method, &str); 2] = [(Method::Paper, "paper"), (Method::Default, "default")];

/// Options of this experiment.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Random time vectors to measure (the paper: 40).
    #[arg(long, default_value_t = 40)]
    pub points: usize,
    /// Seed of the time vectors (vector i depends only on the seed and i;
    /// the default differs from the dataset generator's default seed 1).
    #[arg(long, default_value_t = 40)]
    pub seed: u64,
    /// Histogram bin width, mm.
    #[arg(long = "bin-mm", default_value_t = 1.0)]
    pub bin_mm: f64,
}

/// One validation point.
#[derive(Debug, Clone)]
struct Point {
    times_ms: Vec<f64>,
    /// One prediction per method of [`METHODS`].
    predicted: [Vec3; 2],
    measured: Vec3,
}

impl Point {
    fn errors(&self) -> [f64; 2] {
        self.predicted.map(|p| distance_mm(p, self.measured))
    }
}

/// The errors of one method over the points, mm.
fn errors_of(points: &[Point], m: usize) -> Vec<f64> {
    points.iter().map(|p| p.errors()[m]).collect()
}

/// Runs the experiment; returns the console summary.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    if a.points == 0 {
        return Err(ExperimentError::Options(
            "--points 0: nothing to validate".into(),
        ));
    }
    let rules = TimeRules::of_rig(&ctx.cfg.rig);
    let mut mover = open_rig(ctx, "fk-validation").await?;
    let bar = progress(a.points as u64, "fk-validation");
    let mut points = Vec::new();
    let mut stopped = None;
    let mut missed = Vec::new();
    for i in 0..a.points as u64 {
        let times = times_for(&rules, a.seed, i);
        // the solver first: a solver that cannot answer stops before anything moves
        let mut predicted = [[f64::NAN; 3]; 2];
        for (k, (m, _)) in METHODS.iter().enumerate() {
            predicted[k] = mover
                .predict(&times, *m)
                .await
                .during("asking the solver for its prediction")?
                .position_mm;
        }
        let measured = match mover.drive_from_zero(&times).await {
            Ok((pose, _)) => pose.position_mm,
            Err(why) if why.ends_run => {
                stopped = Some(format!("point {}: {why}", i + 1));
                break;
            }
            // no measured pose (e.g. the beacon not seen): the point is kept
            // in the CSV without a measurement, as the paper dropped its 5 %
            Err(why) => {
                missed.push(format!("point {}: {why}", i + 1));
                [f64::NAN; 3]
            }
        };
        points.push(Point {
            times_ms: times,
            predicted,
            measured,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let vented = mover.empty().await;
    let summary = write_report(a, ctx, &points, &missed, stopped.as_deref())?;
    if let Some(why) = stopped {
        return Err(ExperimentError::Rig(format!(
            "fk-validation stopped after {} points: {why}; the partial report is in {}",
            points.len(),
            ctx.report.dir().display()
        )));
    }
    vented.during("venting at the end")?;
    Ok(summary)
}

fn stats_row(name: &str, s: &ErrorStats) -> Vec<String> {
    vec![
        name.to_string(),
        s.count.to_string(),
        format!("{:.2}", s.mean),
        format!("{:.2}", s.median),
        format!("{:.2}", s.std),
        format!("{:.2}", s.max),
    ]
}

fn write_report(
    a: &Args,
    ctx: &Context<'_>,
    points: &[Point],
    missed: &[String],
    stopped: Option<&str>,
) -> Result<String, ExperimentError> {
    let channels = ctx.cfg.rig.arm.channels();
    let mut header: Vec<String> = vec!["index".into()];
    header.extend((0..channels).map(|c| format!("t{c}_ms")));
    for (_, name) in METHODS {
        header.extend(["x", "y", "z"].map(|ax| format!("{name}_{ax}_mm")));
    }
    header.extend(["measured_x_mm", "measured_y_mm", "measured_z_mm"].map(String::from));
    header.extend(METHODS.map(|(_, name)| format!("{name}_error_mm")));
    let rows: Vec<Vec<f64>> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let mut r = vec![i as f64];
            r.extend(&p.times_ms);
            r.resize(1 + channels, 0.0);
            p.predicted.iter().for_each(|q| r.extend(q));
            r.extend(p.measured);
            r.extend(p.errors());
            r
        })
        .collect();
    let header_refs: Vec<&str> = header.iter().map(String::as_str).collect();
    ctx.report.csv("fk-validation.csv", &header_refs, &rows)?;

    let mut table = Vec::new();
    let mut summary = String::new();
    let mut md = Markdown::new();
    md.heading(1, "Forward kinematics validation")
        .paragraph(&format!(
            "{} random time vectors under the paper's rules (below t_max {:.0} ms, at most {} \
         bladders of a segment; seed {}), each from zero: vent, set, the settled tip measured \
         against the solver's forward kinematics. `paper`: the paper's inverse-distance weighted \
         mean of the 3 nearest dataset samples; `default`: the project's model. Poses from \
         {}. The paper measured 40 points on its arm, whose workspace it gives as about \
         200 × 200 × 100 mm; the simulated rig's is far larger (`paulctl experiment \
         workspace`), so a table of about the same size has its neighbours farther apart.",
            points.len(),
            ctx.cfg.rig.rig.t_max_ms,
            ctx.cfg.rig.safety.max_inflated_per_segment,
            a.seed,
            pose_source_text(ctx)
        ));
    for (k, (_, name)) in METHODS.iter().enumerate() {
        let e = errors_of(points, k);
        let s = stats(&e);
        let file = format!("fk-errors-{name}.png");
        ctx.report.histogram(
            &file,
            &format!("Forward model error ({name} method)"),
            "distance between predicted and reached position (mm)",
            &e,
            a.bin_mm,
        )?;
        md.image(&format!("histogram of the {name} method's errors"), &file);
        table.push(stats_row(&format!("ours, {name}"), &s));
        summary += &format!(
            "fk-validation, {name}: mean {:.2}, median {:.2}, std {:.2} mm over {} points\n",
            s.mean, s.median, s.std, s.count
        );
    }
    summary += &format!(
        "fk-validation, the paper's: mean {:.2}, median {:.2}, std {:.2} mm over 40 points\n",
        paper::FK_MEAN_MM,
        paper::FK_MEDIAN_MM,
        paper::FK_STD_MM
    );
    table.push(vec![
        "paper".into(),
        "40".into(),
        format!("{:.2}", paper::FK_MEAN_MM),
        format!("{:.2}", paper::FK_MEDIAN_MM),
        format!("{:.2}", paper::FK_STD_MM),
        String::new(),
    ]);
    md.table(
        &[
            "",
            "points",
            "mean (mm)",
            "median (mm)",
            "std (mm)",
            "max (mm)",
        ],
        &table,
    );
    if !missed.is_empty() {
        md.paragraph(&format!(
            "{} of {} points have no measured pose (left out of the figures, NaN in the CSV): {}.",
            missed.len(),
            points.len(),
            missed.join("; ")
        ));
        summary += &format!(
            "fk-validation: {} of {} points not measured (first: {})\n",
            missed.len(),
            points.len(),
            missed[0]
        );
    }
    if let Some(why) = stopped {
        md.paragraph(&format!("The run stopped early: {why}."));
    }
    md.paragraph("Raw numbers: `fk-validation.csv` (times, both predictions, the measured position, the errors).");
    ctx.report.markdown(&md)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errors_are_distances_per_method() {
        let p = Point {
            times_ms: vec![0.0; 9],
            predicted: [[3.0, 4.0, -390.0], [0.0, 0.0, -392.0]],
            measured: [0.0, 0.0, -390.0],
        };
        assert_eq!(p.errors(), [5.0, 2.0]);
        assert_eq!(errors_of(&[p.clone(), p], 1), vec![2.0, 2.0]);
    }
}
