//! `paul-solver`: the kinematics solver (see the library, `paul_solver`).

use std::path::PathBuf;

use clap::Parser;
use paul_common::msg::SolverSummary;
use paul_common::runner::{run_service, ServiceArgs};

/// Kinematics solver: loads MCAP datasets and answers `<ns>/solver/fk`,
/// `<ns>/solver/ik`, `<ns>/solver/suggest` and `<ns>/solver/info`.
#[derive(Parser)]
#[command(name = "paul-solver", version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// A dataset MCAP file to load (repeat for several; replaces the rig
    /// file's `[solver] datasets`).
    #[arg(long = "dataset", value_name = "FILE")]
    datasets: Vec<PathBuf>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let datasets = args.datasets.clone();
    let summary_sets = args.datasets;
    run_service(
        "solver",
        args.service,
        move |cfg| {
            let paths = paul_solver::dataset_paths(cfg, &summary_sets);
            SolverSummary {
                datasets: paths.iter().map(|p| p.display().to_string()).collect(),
                t_max_ms: cfg.rig.rig.t_max_ms,
            }
        },
        move |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            let info = ctx.info.take();
            paul_solver::run(ctx.config, ctx.session, datasets, Some(info), shutdown).await
        },
    )
}
