//! `paul-camera`: Camera capture.

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};

/// Camera capture: grabs frames (v4l2, file or simulated), detects the beacon's LED spheres and publishes `<ns>/camera/<cam>/blobs` and throttled images.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service(
        "camera",
        args.service,
        paul_camera::summary,
        paul_camera::run,
    )
}
