//! `paul-viz`: config, wiring and signals only (see the library, `paul_viz`).

use clap::Parser;
use paul_common::runner::{run_service, BoxError, ServiceArgs, UsageError};
use paul_viz::VizError;

/// Live view in Foxglove: a Foxglove WebSocket server (the rig file's `[viz] host`/`port`, 127.0.0.1:8765 by default) streaming the rig's scene, images, valves and campaign from zenoh.
#[derive(Parser)]
#[command(name = "paul-viz", version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service("viz", args.service, paul_viz::summary, |ctx| async move {
        let shutdown = ctx.shutdown.clone().wait();
        paul_viz::run(ctx.config, ctx.session, shutdown)
            .await
            .map_err(|e| match e {
                // The port in use is a start-up error: one line, status 2.
                e @ VizError::Bind { .. } => BoxError::from(UsageError(e.to_string())),
                e => BoxError::from(e),
            })
    })
}
