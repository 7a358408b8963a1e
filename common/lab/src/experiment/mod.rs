//! `paulctl experiment NAME`: the paper's section 5 experiments on whichever
//! rig the config names, each writing a report folder (PNG plots in the
//! style of the paper's figures, the raw numbers as CSV, `report.md` with
//! our figures beside the paper's).
//!
//! - [`bending`]: bending angle of each segment against inflation time;
//! - [`workspace`]: the tip positions of one segment and of the arm;
//! - [`fk_validation`]: 40 random time vectors, predicted against measured;
//! - [`ik_plane`]: points on a horizontal plane, open and closed loop;
//! - [`payload`]: 10 points under each of the paper's payloads;
//! - [`factors`]: the deflation and transition factors swept;
//! - [`protocols`]: the recorder's campaign protocols, ours against the paper's;
//! - [`paper`]: the paper's figures;
//! - [`rig`]: what the experiments that drive the arm share;
//! - [`error`]: why an experiment stopped.

pub mod bending;
pub mod error;
pub mod factors;
pub mod fk_validation;
pub mod ik_plane;
pub mod paper;
pub mod payload;
pub mod protocols;
pub mod rig;
pub mod workspace;

use std::path::PathBuf;
use std::process::ExitCode;

use paul_common::motion::SteerArgs;
use paul_common::runner::ServiceArgs;
use paul_common::LoadedConfig;

use crate::report::Report;
pub use error::{During, ExperimentError};

/// `paulctl experiment`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExperimentArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Report folder (default: `reports/<experiment>` under the current folder).
    #[arg(long, global = true)]
    pub out: Option<PathBuf>,
    #[command(flatten)]
    pub steer: SteerArgs,
    #[command(subcommand)]
    pub name: ExperimentName,
}

/// Which experiment.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum ExperimentName {
    /// Bending angle of one segment against inflation time (100 ms steps),
    /// with 0, 1 and 2 segments below it.
    Bending(bending::Args),
    /// Tip positions of one segment and of the whole arm from a dataset:
    /// scatter views, bounding box, Euler angle ranges.
    Workspace(workspace::Args),
    /// Random time vectors, the solver's prediction against the measured pose.
    FkValidation(fk_validation::Args),
    /// Points on a horizontal plane below the arm, with the tip held
    /// parallel to it and without; open loop, then closed loop.
    IkPlane(ik_plane::Args),
    /// Points under each of the paper's payloads (55, 90, 130, 155 g).
    Payload(payload::Args),
    /// The deflation and transition factors swept around 1.45 and 1.2.
    Factors(factors::Args),
    /// The recorder's campaign protocols, ours against the paper's, on the
    /// same rig and seed: rig time per sample, repeatability, FK error at
    /// equal rig time, where the rig time goes.
    Protocols(protocols::Args),
}

impl ExperimentName {
    /// The name on the command line, and the default report folder.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Bending(_) => "bending",
            Self::Workspace(_) => "workspace",
            Self::FkValidation(_) => "fk-validation",
            Self::IkPlane(_) => "ik-plane",
            Self::Payload(_) => "payload",
            Self::Factors(_) => "factors",
            Self::Protocols(_) => "protocols",
        }
    }
}

/// What every experiment gets: the rig's config, how to reach and steer it,
/// and its report folder.
pub struct Context<'a> {
    pub cfg: &'a LoadedConfig,
    pub service: &'a ServiceArgs,
    pub steer: &'a SteerArgs,
    pub report: Report,
}

/// Runs one experiment and prints where its report is.
pub async fn run(a: ExperimentArgs, cfg: &LoadedConfig) -> Result<ExitCode, ExperimentError> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("reports").join(a.name.name()));
    let ctx = Context {
        cfg,
        service: &a.service,
        steer: &a.steer,
        report: Report::create(&out)?,
    };
    let summary = match &a.name {
        ExperimentName::Bending(x) => bending::run(x, &ctx).await?,
        ExperimentName::Workspace(x) => workspace::run(x, &ctx).await?,
        ExperimentName::FkValidation(x) => fk_validation::run(x, &ctx).await?,
        ExperimentName::IkPlane(x) => ik_plane::run(x, &ctx).await?,
        ExperimentName::Payload(x) => payload::run(x, &ctx).await?,
        ExperimentName::Factors(x) => factors::run(x, &ctx).await?,
        ExperimentName::Protocols(x) => protocols::run(x, &ctx).await?,
    };
    print!("{summary}");
    println!("report: {}", out.join("report.md").display());
    Ok(ExitCode::SUCCESS)
}

/// A progress bar of `n` steps for a long run (hidden when not on a terminal).
pub fn progress(n: u64, what: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(n);
    if let Ok(style) = indicatif::ProgressStyle::with_template(
        "{msg} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})",
    ) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_message(what.to_string());
    bar
}

/// Mean, median, standard deviation and maximum of errors (NaN skipped).
pub fn stats(v: &[f64]) -> paul_common::msg::ErrorStats {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    paul_kinematics::eval::stats(&finite)
}

/// `n` of `points`, spread out: the first, then each time the one farthest
/// from those chosen (farthest-point sampling).
pub fn spread(points: &[[f64; 3]], n: usize) -> Vec<[f64; 3]> {
    let mut chosen: Vec<[f64; 3]> = points.first().copied().into_iter().collect();
    while chosen.len() < n.min(points.len()) {
        let far = points.iter().max_by(|a, b| {
            let da = nearest(&chosen, a);
            let db = nearest(&chosen, b);
            da.total_cmp(&db)
        });
        match far {
            Some(p) if nearest(&chosen, p) > 0.0 => chosen.push(*p),
            _ => break,
        }
    }
    chosen
}

fn nearest(set: &[[f64; 3]], p: &[f64; 3]) -> f64 {
    set.iter()
        .map(|q| paul_common::geometry::distance_mm(*q, *p))
        .fold(f64::INFINITY, f64::min)
}
