//! `paul-sim`: the simulated PAUL rig (emulated bench, arm physics, truth).

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};
use paul_sim::service::{self, SimOverrides};

/// The simulated PAUL rig: an emulated valve bench (the board's own firmware
/// logic) behind a pseudo-terminal, the arm's physics, and its ground truth
/// on `<ns>/sim/truth`. Faults are injected at run time on `<ns>/sim/control`
/// (see `paulctl sim --help`).
#[derive(Parser)]
#[command(version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// Tip payload, grams (overrides `sim.payload_g`; the paper tried 55–155 g).
    #[arg(long)]
    payload_g: Option<f64>,
    /// Seed of every random draw (overrides `sim.seed`).
    #[arg(long)]
    seed: Option<u64>,
}

fn main() -> std::process::ExitCode {
    let args = Args::parse();
    let overrides = SimOverrides {
        payload_g: args.payload_g,
        seed: args.seed,
    };
    run_service(
        "sim",
        args.service,
        service::summary,
        move |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            service::run(ctx.config, ctx.session, overrides, shutdown).await
        },
    )
}
