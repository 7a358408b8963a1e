//! `paul-triangulator`: config, wiring and signals only (see the library,
//! `paul_triangulator`).

use clap::Parser;
use paul_common::runner::{run_service, BoxError, ServiceArgs};

/// Beacon triangulator: pairs the cameras' detections by time, triangulates the three spheres and publishes `<ns>/beacon/pose`.
#[derive(Parser)]
#[command(name = "paul-triangulator", version)]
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
        |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            paul_triangulator::run(ctx.config, ctx.session, shutdown)
                .await
                .map_err(BoxError::from)
        },
    )
}
