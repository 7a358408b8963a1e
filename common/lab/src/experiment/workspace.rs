//! `paulctl experiment workspace`: the tip positions of one segment and of
//! the whole arm (paper §5, "Workspace Analysis").
//!
//! The arm's workspace comes from the datasets (every sample's tip position
//! and Z-Y-X Euler angles): its bounding box and the Euler angle ranges,
//! beside the paper's 200 × 200 × 100 mm and 37..111, −42..40, −130..57°.
//! One segment's workspace (the paper's three spherical surfaces) comes from
//! the datasets' samples with only segment 0 inflated when there are enough
//! of them, otherwise it is measured on the live rig: random times of
//! segment 0 only under the paper's rules, each from zero.

use std::path::PathBuf;

use paul_common::msg::{DatasetSample, EulerZyxDeg, Vec3};
use paul_rig::times::{times_for, TimeRules};

use super::rig::{open_rig, pose_source_text};
use super::{paper, progress, Context, During, ExperimentError};
use crate::report::Markdown;

/// Dataset samples with only segment 0 inflated needed to skip the live run.
pub const MIN_SEGMENT_SAMPLES: usize = 20;

/// Options of this experiment.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Dataset MCAP file (repeatable; default: the rig file's `[solver] datasets`).
    #[arg(long = "dataset")]
    pub datasets: Vec<PathBuf>,
    /// One segment: samples measured on the live rig when the datasets hold
    /// fewer than 20 with only segment 0 inflated.
    #[arg(long = "segment-samples", default_value_t = 60)]
    pub segment_samples: usize,
    /// Seed of the live one-segment time vectors.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// One tip pose and the times that produced it.
#[derive(Debug, Clone, PartialEq)]
pub struct TipSample {
    pub times_ms: Vec<f64>,
    pub position_mm: Vec3,
    pub euler_zyx_deg: EulerZyxDeg,
}

impl TipSample {
    fn of(s: &DatasetSample) -> Self {
        TipSample {
            times_ms: s.times_pct.iter().map(|p| p * s.t_max_ms / 100.0).collect(),
            position_mm: s.position_mm,
            euler_zyx_deg: s.euler_zyx_deg,
        }
    }
    fn finite(&self) -> bool {
        self.position_mm
            .iter()
            .chain(&self.euler_zyx_deg)
            .all(|v| v.is_finite())
    }
}

/// Whether only segment 0's bladders (the first `bladders_per_segment`
/// channels) hold air; `rest_too` also admits the all-zero vector.
pub fn only_segment_0(times_ms: &[f64], bladders_per_segment: usize, rest_too: bool) -> bool {
    let (first, others) = times_ms.split_at(bladders_per_segment.min(times_ms.len()));
    others.iter().all(|&t| t == 0.0) && (rest_too || first.iter().any(|&t| t > 0.0))
}

/// Per axis `(min, max)` of the points; `None` without any point.
pub fn bounding_box(points: &[Vec3]) -> Option<[(f64, f64); 3]> {
    if points.is_empty() {
        return None;
    }
    Some(std::array::from_fn(|k| {
        points
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                (lo.min(p[k]), hi.max(p[k]))
            })
    }))
}

/// The smallest arc of angles (degrees) that holds every value, as
/// `(lo, hi)` with `lo` in [−180, 180) and `hi − lo` its width: angles on
/// both sides of ±180° give a range across it (e.g. 170..190), not −170..170.
pub fn angle_range_deg(values: &[f64]) -> Option<(f64, f64)> {
    let mut a: Vec<f64> = values
        .iter()
        .filter(|v| v.is_finite())
        .map(|v| (v + 180.0).rem_euclid(360.0) - 180.0)
        .collect();
    if a.is_empty() {
        return None;
    }
    a.sort_by(f64::total_cmp);
    let n = a.len();
    // the largest gap between neighbours, the one across ±180 included
    let (mut gap, mut after) = (a[0] + 360.0 - a[n - 1], 0);
    for i in 1..n {
        if a[i] - a[i - 1] > gap {
            gap = a[i] - a[i - 1];
            after = i;
        }
    }
    let lo = a[after];
    Some((lo, lo + 360.0 - gap))
}

/// Bounding box and Euler ranges of a set of tip samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Extent {
    pub count: usize,
    pub bounds: [(f64, f64); 3],
    pub euler: [(f64, f64); 3],
}

impl Extent {
    pub fn of(samples: &[TipSample]) -> Option<Extent> {
        let points: Vec<Vec3> = samples.iter().map(|s| s.position_mm).collect();
        let bounds = bounding_box(&points)?;
        let euler = [0, 1, 2].map(|k| {
            let v: Vec<f64> = samples.iter().map(|s| s.euler_zyx_deg[k]).collect();
            angle_range_deg(&v).unwrap_or((f64::NAN, f64::NAN))
        });
        Some(Extent {
            count: samples.len(),
            bounds,
            euler,
        })
    }
    pub fn size(&self) -> [f64; 3] {
        self.bounds.map(|(lo, hi)| hi - lo)
    }
}

/// Where the one-segment samples came from, or why there are none.
enum SegmentPart {
    Dataset(Vec<TipSample>),
    /// The samples, the ones without a measured pose, why the run stopped early.
    Live(Vec<TipSample>, Vec<String>, Option<String>),
    Missing(String),
}

/// The dataset files: the options', else the rig file's, resolved.
fn dataset_files(a: &Args, ctx: &Context<'_>) -> Result<Vec<PathBuf>, ExperimentError> {
    let files: Vec<PathBuf> = if a.datasets.is_empty() {
        ctx.cfg
            .rig
            .solver
            .datasets
            .iter()
            .map(|p| ctx.cfg.resolve(p))
            .collect()
    } else {
        a.datasets.clone()
    };
    if files.is_empty() {
        return Err(ExperimentError::Options(format!(
            "no dataset: pass --dataset F (an MCAP dataset, e.g. from `paulctl campaign` or \
             `paulctl dataset generate`) or list files in `[solver] datasets` of {}",
            ctx.cfg.path.display()
        )));
    }
    if let Some(f) = files.iter().find(|f| !f.exists()) {
        return Err(ExperimentError::Options(format!(
            "dataset file {} does not exist: pass --dataset F or fix `[solver] datasets` in {}",
            f.display(),
            ctx.cfg.path.display()
        )));
    }
    Ok(files)
}

/// Runs the experiment; returns the console summary.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    let files = dataset_files(a, ctx)?;
    let union = paul_common::dataset::read_datasets(&files)
        .during_with(|| format!("reading {}", show_files(&files)))?;
    let arm: Vec<TipSample> = union
        .samples
        .iter()
        .map(TipSample::of)
        .filter(TipSample::finite)
        .collect();
    if arm.is_empty() {
        return Err(ExperimentError::Rig(format!(
            "the datasets hold no sample with a valid pose: {}",
            show_files(&files)
        )));
    }
    let bps = ctx.cfg.rig.arm.bladders_per_segment;
    let from_data: Vec<TipSample> = arm
        .iter()
        .filter(|s| only_segment_0(&s.times_ms, bps, true))
        .cloned()
        .collect();
    let inflated = from_data
        .iter()
        .filter(|s| only_segment_0(&s.times_ms, bps, false))
        .count();
    let segment = if inflated >= MIN_SEGMENT_SAMPLES {
        SegmentPart::Dataset(from_data)
    } else if a.segment_samples == 0 {
        SegmentPart::Missing(format!(
            "the datasets hold {inflated} samples with only segment 0 inflated (fewer than \
             {MIN_SEGMENT_SAMPLES}) and --segment-samples is 0"
        ))
    } else {
        measure_segment(a, ctx, inflated).await
    };
    write_report(ctx, &files, &arm, &segment)
}

fn show_files(files: &[PathBuf]) -> String {
    files
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// Segment 0's workspace measured on the live rig: random times of its
/// bladders only, each from zero; the rest pose as the centre point.
async fn measure_segment(a: &Args, ctx: &Context<'_>, in_data: usize) -> SegmentPart {
    let mut mover = match open_rig(ctx, "workspace").await {
        Ok(m) => m,
        Err(e) => {
            return SegmentPart::Missing(format!(
                "the datasets hold {in_data} samples with only segment 0 inflated (fewer than \
                 {MIN_SEGMENT_SAMPLES}) and no rig could be reached to measure them: {e}"
            ))
        }
    };
    let rig = &ctx.cfg.rig;
    let rules = TimeRules {
        segments: 1,
        ..TimeRules::of_rig(rig)
    };
    let channels = rig.arm.channels();
    let mut out = Vec::new();
    let mut stopped = None;
    let mut missed = Vec::new();
    match mover.vent().await {
        Ok(rest) => out.push(TipSample {
            times_ms: vec![0.0; channels],
            position_mm: rest.position_mm,
            euler_zyx_deg: rest.euler_zyx_deg,
        }),
        Err(why) => stopped = Some(format!("venting: {why}")),
    }
    let bar = progress(a.segment_samples as u64, "segment 0 workspace");
    for i in 0..a.segment_samples as u64 {
        if stopped.is_some() {
            break;
        }
        let mut times = times_for(&rules, a.seed, i);
        times.resize(channels, 0.0);
        match mover.drive_from_zero(&times).await {
            Ok((pose, _)) => out.push(TipSample {
                times_ms: times,
                position_mm: pose.position_mm,
                euler_zyx_deg: pose.euler_zyx_deg,
            }),
            Err(why) if why.ends_run => stopped = Some(format!("sample {}: {why}", i + 1)),
            Err(why) => missed.push(format!("sample {}: {why}", i + 1)),
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    if let Err(why) = mover.empty().await {
        stopped.get_or_insert(format!("venting at the end: {why}"));
    }
    SegmentPart::Live(out, missed, stopped)
}

fn fmt_range((lo, hi): (f64, f64)) -> String {
    format!("{lo:.0} .. {hi:.0}")
}

fn rows_of(samples: &[TipSample]) -> Vec<Vec<f64>> {
    samples
        .iter()
        .map(|s| {
            let mut r: Vec<f64> = s.position_mm.to_vec();
            r.extend(s.euler_zyx_deg);
            r.extend(&s.times_ms);
            r
        })
        .collect()
}

fn write_csv(ctx: &Context<'_>, name: &str, samples: &[TipSample]) -> Result<(), ExperimentError> {
    let channels = ctx.cfg.rig.arm.channels();
    let times: Vec<String> = (0..channels).map(|c| format!("t{c}_ms")).collect();
    let mut header = vec!["x_mm", "y_mm", "z_mm", "yaw_deg", "pitch_deg", "roll_deg"];
    header.extend(times.iter().map(String::as_str));
    let rows: Vec<Vec<f64>> = rows_of(samples)
        .into_iter()
        .map(|mut r| {
            r.resize(header.len(), 0.0);
            r
        })
        .collect();
    ctx.report.csv(name, &header, &rows)?;
    Ok(())
}

fn write_report(
    ctx: &Context<'_>,
    files: &[PathBuf],
    arm: &[TipSample],
    segment: &SegmentPart,
) -> Result<String, ExperimentError> {
    let Some(ext) = Extent::of(arm) else {
        return Err(ExperimentError::Rig("no arm samples".into()));
    };
    let points = |s: &[TipSample]| -> Vec<[f64; 3]> { s.iter().map(|s| s.position_mm).collect() };
    ctx.report.scatter_views(
        "workspace-arm.png",
        "Workspace of the arm (tip positions)",
        &[("arm".to_string(), points(arm))],
    )?;
    write_csv(ctx, "workspace-arm.csv", arm)?;
    let size = ext.size();
    let p = paper::WORKSPACE_BOX_MM;
    let pe = paper::WORKSPACE_EULER_DEG;
    let mut summary = format!(
        "workspace, arm ({} samples): box {:.0} x {:.0} x {:.0} mm (paper {:.0} x {:.0} x {:.0})\n\
         workspace, arm: euler z {}, y {}, x {} deg (paper {}, {}, {})\n",
        ext.count,
        size[0],
        size[1],
        size[2],
        p[0],
        p[1],
        p[2],
        fmt_range(ext.euler[0]),
        fmt_range(ext.euler[1]),
        fmt_range(ext.euler[2]),
        fmt_range((pe[0][0], pe[0][1])),
        fmt_range((pe[1][0], pe[1][1])),
        fmt_range((pe[2][0], pe[2][1])),
    );

    let mut md = Markdown::new();
    md.heading(1, "Workspace").paragraph(&format!(
        "Tip positions and Z-Y-X Euler angles (yaw about z, pitch about y, roll about x) of every \
         sample with a valid pose in {} ({} samples). Euler ranges are the smallest arc holding \
         every value (a range may run across ±180°).",
        show_files(files),
        ext.count
    ));
    md.heading(2, "The arm");
    md.image(
        "arm workspace: top, front and side views",
        "workspace-arm.png",
    );
    let vol_dm3 = size.iter().product::<f64>() / 1e6;
    let mut rows = vec![
        vec![
            "bounding box (mm)".into(),
            format!("{:.0} × {:.0} × {:.0}", size[0], size[1], size[2]),
            format!("{:.0} × {:.0} × {:.0}", p[0], p[1], p[2]),
        ],
        vec![
            "box volume (dm³)".into(),
            format!("{vol_dm3:.1}"),
            format!("{:.1}", p.iter().product::<f64>() / 1e6),
        ],
    ];
    for (axis, b) in ["x", "y", "z"].iter().zip(ext.bounds) {
        rows.push(vec![
            format!("{axis} range (mm)"),
            fmt_range(b),
            String::new(),
        ]);
    }
    let names = [
        "Euler z (yaw, deg)",
        "Euler y (pitch, deg)",
        "Euler x (roll, deg)",
    ];
    for ((name, e), pr) in names.iter().zip(ext.euler).zip(pe) {
        rows.push(vec![
            name.to_string(),
            fmt_range(e),
            fmt_range((pr[0], pr[1])),
        ]);
    }
    md.table(&["", "ours", "paper"], &rows);
    md.paragraph(
        "The paper's box cannot hold for this geometry: with about 40° of bend per segment \
         (the paper's own bending figure, which the simulated rig is calibrated to) one segment \
         alone swings the tip about ±190 mm, so the three-segment workspace is wider than \
         200 × 200 × 100 mm (`../shared/DESIGN.md` §5, Calibration targets: about \
         570 × 540 × 200 mm at t_max 1000 ms on the simulated rig). The figures here are the \
         rig's as it is, not tuned to the paper's. The paper does not say in which frame or \
         convention its Euler ranges are (their first range, 37..111°, is not centred on a \
         straight arm); ours are Z-Y-X in the rig frame, all three zero at rest.",
    );

    md.heading(2, "One segment");
    let seg_samples = match segment {
        SegmentPart::Dataset(s) => {
            md.paragraph(&format!(
                "{} dataset samples with only segment 0 inflated (segments 1 and 2 straight below it).",
                s.len()
            ));
            Some(("dataset", s))
        }
        SegmentPart::Live(s, missed, stopped) => {
            md.paragraph(&format!(
                "The datasets hold fewer than {MIN_SEGMENT_SAMPLES} samples with only segment 0 \
                 inflated, so {} were measured on the live rig: random times of segment 0's \
                 bladders only (at most {} inflated, below t_max {:.0} ms; the others zero), \
                 each from zero (vent, then set), the first point the vented rest pose; \
                 poses from {}.",
                s.len(),
                ctx.cfg.rig.safety.max_inflated_per_segment,
                ctx.cfg.rig.rig.t_max_ms,
                pose_source_text(ctx)
            ));
            if !missed.is_empty() {
                md.paragraph(&format!(
                    "{} samples have no measured pose (left out): {}.",
                    missed.len(),
                    missed.join("; ")
                ));
                summary += &format!(
                    "workspace, segment 0: {} samples not measured (first: {})\n",
                    missed.len(),
                    missed[0]
                );
            }
            if let Some(why) = stopped {
                md.paragraph(&format!("The live run stopped early: {why}."));
                summary += &format!("workspace, segment 0: the live run stopped early: {why}\n");
            }
            Some(("live rig", s))
        }
        SegmentPart::Missing(why) => {
            md.paragraph(&format!("No one-segment workspace: {why}."));
            summary += &format!("workspace, segment 0: none: {why}\n");
            None
        }
    };
    if let Some((source, s)) = seg_samples {
        if let Some(e) = Extent::of(s) {
            let sz = e.size();
            ctx.report.scatter_views(
                "workspace-segment.png",
                "Workspace of one segment (segment 0, tip positions)",
                &[(format!("segment 0 ({source})"), points(s))],
            )?;
            write_csv(ctx, "workspace-segment.csv", s)?;
            md.image(
                "one-segment workspace: top, front and side views",
                "workspace-segment.png",
            );
            md.table(
                &["", "segment 0"],
                &[
                    vec![
                        "bounding box (mm)".into(),
                        format!("{:.0} × {:.0} × {:.0}", sz[0], sz[1], sz[2]),
                    ],
                    vec!["Euler z (deg)".into(), fmt_range(e.euler[0])],
                    vec!["Euler y (deg)".into(), fmt_range(e.euler[1])],
                    vec!["Euler x (deg)".into(), fmt_range(e.euler[2])],
                ],
            );
            md.paragraph(
                "The paper: a surface, the union of three roughly spherical surfaces meeting at \
                 the rest point (at most two bladders inflated leaves two degrees of freedom).",
            );
            summary += &format!(
                "workspace, segment 0 ({} samples, {source}): box {:.0} x {:.0} x {:.0} mm\n",
                s.len(),
                sz[0],
                sz[1],
                sz[2]
            );
        }
    }
    let files = if matches!(segment, SegmentPart::Missing(_)) {
        "`workspace-arm.csv`"
    } else {
        "`workspace-arm.csv`, `workspace-segment.csv`"
    };
    md.paragraph(&format!(
        "Raw numbers: {files} (position, Euler angles, times)."
    ));
    ctx.report.markdown(&md)?;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_segment_filter() {
        assert!(only_segment_0(
            &[100.0, 0.0, 250.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            3,
            false
        ));
        assert!(!only_segment_0(
            &[100.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0, 0.0, 0.0],
            3,
            false
        ));
        assert!(!only_segment_0(&[0.0; 9], 3, false));
        assert!(only_segment_0(&[0.0; 9], 3, true));
        assert!(!only_segment_0(
            &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            3,
            true
        ));
    }

    #[test]
    fn bounding_box_of_known_points() {
        let b = bounding_box(&[
            [0.0, 5.0, -400.0],
            [-100.0, 20.0, -300.0],
            [100.0, -10.0, -350.0],
        ])
        .unwrap();
        assert_eq!(b, [(-100.0, 100.0), (-10.0, 20.0), (-400.0, -300.0)]);
        assert!(bounding_box(&[]).is_none());
    }

    #[test]
    fn angle_ranges_plain_and_across_180() {
        assert_eq!(angle_range_deg(&[37.0, 111.0, 50.0]), Some((37.0, 111.0)));
        assert_eq!(angle_range_deg(&[-42.0, 40.0, 0.0]), Some((-42.0, 40.0)));
        // across ±180: 170 .. 190, not -170 .. 170
        let (lo, hi) = angle_range_deg(&[170.0, -170.0, 179.0]).unwrap();
        assert!(
            (lo - 170.0).abs() < 1e-9 && (hi - 190.0).abs() < 1e-9,
            "{lo} {hi}"
        );
        assert_eq!(angle_range_deg(&[5.0]), Some((5.0, 5.0)));
        assert_eq!(angle_range_deg(&[f64::NAN]), None);
    }

    #[test]
    fn extent_sizes_and_ranges() {
        let s = |p: Vec3, e: EulerZyxDeg| TipSample {
            times_ms: vec![0.0; 9],
            position_mm: p,
            euler_zyx_deg: e,
        };
        let e = Extent::of(&[
            s([-100.0, -100.0, -400.0], [37.0, -42.0, -130.0]),
            s([100.0, 100.0, -300.0], [111.0, 40.0, 57.0]),
            s([0.0, 0.0, -390.0], [50.0, 0.0, 0.0]),
        ])
        .unwrap();
        assert_eq!(e.size(), [200.0, 200.0, 100.0]);
        assert_eq!(e.euler, [(37.0, 111.0), (-42.0, 40.0), (-130.0, 57.0)]);
        assert_eq!(e.count, 3);
        // two values alone: the shorter arc, across ±180
        assert_eq!(angle_range_deg(&[-130.0, 57.0]), Some((57.0, 230.0)));
    }
}
