//! `paul-solver`: Kinematics solver.

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};

/// Kinematics solver: loads MCAP datasets and answers `<ns>/solver/fk`, `<ns>/solver/ik` and `<ns>/solver/info`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service(
        "solver",
        args.service,
        paul_solver::summary,
        paul_solver::run,
    )
}
