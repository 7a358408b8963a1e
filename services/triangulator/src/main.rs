//! `paul-triangulator`: Beacon triangulator.

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};

/// Beacon triangulator: pairs the cameras' detections by time, triangulates the three spheres and publishes `<ns>/beacon/pose`.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service(
        "triangulator",
        args.service,
        paul_triangulator::summary,
        paul_triangulator::run,
    )
}
