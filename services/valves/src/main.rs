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
    /// Baud rate (overrides `valves.baud`; 1200 is refused).
    #[arg(long)]
    baud: Option<u32>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    let overrides = Overrides {
        port: args.port,
        baud: args.baud,
    };
    if overrides.baud == Some(paul_valves::driver::ERASE_BAUD) {
        return paul_common::runner::usage_error(
            "valves",
            "--baud 1200 is refused: opening a Due at 1200 baud erases its flash; use 115200",
        );
    }
    let summary_overrides = overrides.clone();
    run_service(
        "valves",
        args.service,
        move |cfg| {
            let v = &cfg.rig.valves;
            serde_json::json!({
                "port": summary_overrides.port.clone().unwrap_or_else(|| cfg.resolve(&v.port)),
                "baud": summary_overrides.baud.unwrap_or(v.baud),
                "heartbeat_ms": v.heartbeat_ms,
                "state_period_ms": v.state_period_ms,
                "safety": cfg.rig.safety,
            })
        },
        move |ctx| async move {
            paul_valves::run(
                ctx.session.clone(),
                ctx.keys.clone(),
                ctx.config.clone(),
                overrides,
                ctx.shutdown.clone().wait(),
            )
            .await
            .map_err(|e| e.into())
        },
    )
}
