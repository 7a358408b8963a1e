//! `paul-recorder`: the dataset recorder (see the library, `paul_recorder`).

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};

/// Dataset recorder: runs sampling campaigns and records dataset samples, poses, images and valve states to MCAP.
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service(
        "recorder",
        args.service,
        paul_recorder::summary,
        |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            paul_recorder::run(ctx.config, ctx.session, shutdown).await
        },
    )
}
