//! `paul-valves`: the valve gateway. Owns the bench's serial port and serves
//! `<ns>/valves/*` (see the library, `paul_valves`).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use paul_common::runner::{run_service, ServiceArgs};
use paul_valves::Overrides;

/// The PAUL valve gateway.
#[derive(Debug, Parser)]
#[command(name = "paul-valves", version)]
struct Args {
    #[command(flatten)]
    service: ServiceArgs,
    /// Serial device of the bench (overrides `valves.port`).
    #[arg(long, value_name = "PATH")]
    port: Option<PathBuf>,
    /// Baud rate (overrides `valves.baud`; 1200 is refused: it erases a Due).
    #[arg(long)]
    baud: Option<paul_protocol::Baud>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let overrides = Overrides {
        port: args.port,
        baud: args.baud,
    };
    let summary_overrides = overrides.clone();
    run_service(
        "valves",
        args.service,
        move |cfg| paul_valves::summary(cfg, &summary_overrides),
        move |ctx| async move {
            let shutdown = ctx.shutdown.clone().wait();
            paul_valves::run(ctx.config, ctx.session, overrides, shutdown).await
        },
    )
}
