//! `paul-motion`: the motion service (see the library, `paul_motion`).

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};

/// Motion service: closed-loop moves and paths for any tool, over
/// `<ns>/motion/move`, `<ns>/motion/path`, `<ns>/motion/drive`,
/// `<ns>/motion/stop`, `<ns>/motion/progress` and `<ns>/motion/info`,
/// holding the valves while it drives them.
#[derive(Parser)]
#[command(name = "paul-motion", version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    run_service(
        "motion",
        args.service,
        paul_motion::summary,
        |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            let info = ctx.info.take();
            paul_motion::run(ctx.config, ctx.session, info, shutdown).await
        },
    )
}
