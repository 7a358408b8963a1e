//! `paulctl`: the command line of the PAUL rig.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use paul_common::alive::{self, Status};
use paul_common::runner::{self, ServiceArgs};
use paul_common::{Keys, LoadedConfig};
use paul_ctl::dataset::{self, DatasetCmd};
use paul_ctl::sim::{self, SimCmd};
use paul_ctl::up::{up, UpOptions};
use paul_ctl::valves::{self, ValvesCmd};

/// Drive and inspect a PAUL soft-arm rig (real or simulated).
///
/// Every command reads the rig file (`--config`, default deploy/sim.toml) and
/// joins the rig's zenoh network as it says; zenoh's `-m/-e/-l` options
/// override it, to reach a rig on another machine.
#[derive(Parser)]
#[command(name = "paulctl", version)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start the rig's services (the `[launch]` list) as child processes, print
    /// their logs prefixed with their names, start again one that dies (with
    /// back-off), stop them all on Ctrl-C/SIGTERM.
    Up(UpArgs),
    /// Which services are alive, per instance (from liveliness tokens).
    Status(StatusArgs),
    /// Inject faults into the simulated rig, change its payload, read its truth.
    Sim(SimArgs),
    /// Generate a dataset from the simulated physics, or summarise dataset files.
    Dataset(DatasetArgs),
    /// Drive the valve bench by hand: inflate, exhaust, set, vent, e-stop, rearm, LED, state.
    Valves(ValvesArgs),
    /// Forward kinematics: nine times -> pose (the solver, or --dataset in-process).
    Fk(paul_ctl::kinematics::FkArgs),
    /// Inverse kinematics: position (and orientation) -> nine times.
    Ik(paul_ctl::kinematics::IkArgs),
    /// The paper's validation of both methods on held-out samples.
    Eval(paul_ctl::kinematics::EvalArgs),
    /// The solver's table and its `default` model: how many samples, from
    /// which datasets, and what the model was fitted on and learnt.
    Solver(paul_ctl::kinematics::SolverArgs),
    /// Record zenoh keys to MCAP with the recorder: start, stop, status.
    Record(paul_ctl::record::RecordArgs),
    /// Sampling campaigns run by the recorder: start, status, stop, resume.
    Campaign(paul_ctl::campaign::CampaignArgs),
    /// Republish a recording's messages with their recorded timing.
    Replay(paul_ctl::replay::ReplayArgs),
    /// Calibrate the cameras from their images: lenses (intrinsics), then
    /// their poses in the rig frame (extrinsics); writes `[calibration] file`.
    Calibrate(paul_ctl::calibrate::CalibrateArgs),
    /// Move the tip to a position (and orientation) through the motion
    /// service: IK, the valves, the settled pose measured; `--closed-loop`
    /// corrects from the cameras.
    Move(paul_ctl::motion::MoveArgs),
    /// Move through a file of targets (CSV or JSON), or draw a shape
    /// (`--shape square|triangle|circle`), without returning to zero.
    Path(paul_ctl::motion::PathArgs),
    /// The motion service: stop the running move or path, or what it is doing.
    Motion(paul_ctl::motion::MotionArgs),
    /// Rerun one of the paper's experiments; writes a report folder (plots, CSV, report.md).
    Experiment(paul_lab::experiment::ExperimentArgs),
    /// The zenohd router's files: its config with access control, the users'
    /// passwords, a check of a config; needs no rig.
    Router(paul_ctl::router::RouterArgs),
}

#[derive(clap::Args)]
struct ValvesArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    cmd: ValvesCmd,
}

#[derive(clap::Args)]
struct DatasetArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    cmd: DatasetCmd,
}

#[derive(clap::Args)]
struct SimArgs {
    #[command(flatten)]
    service: ServiceArgs,
    #[command(subcommand)]
    cmd: SimCmd,
}

#[derive(clap::Args)]
struct UpArgs {
    #[command(flatten)]
    service: ServiceArgs,
    /// Folder of the paul-* binaries (default: beside paulctl).
    #[arg(long)]
    bin_dir: Option<std::path::PathBuf>,
    /// How long to wait for every service to come alive, seconds.
    #[arg(long, default_value_t = 30)]
    alive_timeout: u64,
    /// How long a service gets to stop after SIGTERM before SIGKILL, seconds.
    #[arg(long, default_value_t = 5)]
    grace: u64,
    /// Start a zenohd router with this config first (`paulctl router config`)
    /// and make every service its client, at the config's first listen endpoint.
    #[arg(long, value_name = "ROUTER_CONFIG")]
    router: Option<std::path::PathBuf>,
    /// A folder of `<user>.cred` files (`paulctl router passwords`): each
    /// service signs in as `<service>@<namespace>`, paulctl as `operator@<namespace>`.
    #[arg(long, value_name = "DIR")]
    credentials: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
struct StatusArgs {
    #[command(flatten)]
    service: ServiceArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// How long to collect liveliness answers, milliseconds.
    #[arg(long, default_value_t = 1500)]
    wait_ms: u64,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    runner::init_logging();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("tokio runtime");
    if let Cmd::Router(a) = cli.cmd {
        return match paul_ctl::router::run(a) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("paulctl: error: {e:#}");
                ExitCode::FAILURE
            }
        };
    }
    let config = match &cli.cmd {
        Cmd::Router(_) => unreachable!("handled above"),
        Cmd::Up(a) => &a.service.config,
        Cmd::Status(a) => &a.service.config,
        Cmd::Sim(a) => &a.service.config,
        Cmd::Dataset(a) => &a.service.config,
        Cmd::Valves(a) => &a.service.config,
        Cmd::Fk(a) => &a.service.config,
        Cmd::Ik(a) => &a.service.config,
        Cmd::Eval(a) => &a.service.config,
        Cmd::Solver(a) => &a.service.config,
        Cmd::Record(a) => &a.service.config,
        Cmd::Campaign(a) => &a.service.config,
        Cmd::Calibrate(a) => &a.service.config,
        Cmd::Replay(a) => &a.service.config,
        Cmd::Move(a) => &a.service.config,
        Cmd::Path(a) => &a.service.config,
        Cmd::Motion(a) => &a.service.config,
        Cmd::Experiment(a) => &a.service.config,
    };
    let loaded = match runner::load_config(config) {
        Ok(c) => c,
        Err(e) => return runner::usage_error("paulctl", e),
    };
    let result = rt.block_on(async move {
        match cli.cmd {
            Cmd::Up(a) => {
                let opts = UpOptions {
                    bin_dir: a.bin_dir,
                    alive_timeout: Duration::from_secs(a.alive_timeout),
                    grace: Duration::from_secs(a.grace),
                    router: a.router,
                    credentials: a.credentials,
                };
                up(opts, loaded, &a.service.zenoh, runner::signal_shutdown()).await
            }
            Cmd::Status(a) => status_cmd(a, loaded).await,
            Cmd::Sim(a) => {
                let session = open_session(&a.service, &loaded).await?;
                let keys = Keys::new(loaded.rig.rig.namespace.clone());
                let r = sim::run(a.cmd, &session, &keys).await;
                let _ = session.close().await;
                r.map(|()| ExitCode::SUCCESS)
            }
            Cmd::Dataset(a) => dataset::run(a.cmd, &loaded).map(|()| ExitCode::SUCCESS),
            Cmd::Valves(a) => {
                let session = open_session(&a.service, &loaded).await?;
                let keys = Keys::new(loaded.rig.rig.namespace.clone());
                let r = valves::run(a.cmd, &session, &keys).await;
                let _ = session.close().await;
                r.map(|()| ExitCode::SUCCESS)
            }
            Cmd::Fk(a) => paul_ctl::kinematics::fk(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Ik(a) => paul_ctl::kinematics::ik(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Eval(a) => paul_ctl::kinematics::eval(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Solver(a) => paul_ctl::kinematics::solver(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Record(a) => paul_ctl::record::run(a, &loaded).await,
            Cmd::Campaign(a) => paul_ctl::campaign::run(a, &loaded).await,
            Cmd::Replay(a) => paul_ctl::replay::run(a, &loaded).await,
            Cmd::Move(a) => paul_ctl::motion::run_move(a, &loaded).await,
            Cmd::Path(a) => paul_ctl::motion::run_path(a, &loaded).await,
            Cmd::Motion(a) => paul_ctl::motion::run_motion(a, &loaded).await,
            Cmd::Experiment(a) => paul_lab::experiment::run(a, &loaded).await,
            Cmd::Calibrate(a) => paul_ctl::calibrate::run(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Router(_) => unreachable!("handled before the rig file is read"),
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("paulctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn open_session(args: &ServiceArgs, cfg: &LoadedConfig) -> anyhow::Result<zenoh::Session> {
    paul_common::session::open(cfg, paul_common::session::Participant::Tool, &args.zenoh)
        .await
        .context("joining the rig's zenoh network")
}

async fn status_cmd(a: StatusArgs, cfg: LoadedConfig) -> anyhow::Result<ExitCode> {
    let session = open_session(&a.service, &cfg).await?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let live = alive::live_services(&session, &keys, Duration::from_millis(a.wait_ms))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness query failed: {e}"))?;
    let st = Status::new(keys.namespace(), &live, &paul_ctl::up::launch_list(&cfg)?);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&st)?);
    } else {
        print!("{}", st.table());
    }
    let _ = session.close().await;
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every command, as `paulctl <path> --<flag>`, that
    /// `--help` would list without a word of explanation.
    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let name = arg.get_id().as_str();
            if matches!(name, "help" | "version") {
                continue;
            }
            if arg.get_help().is_none() && arg.get_long_help().is_none() {
                out.push(format!("{path} {name}"));
            }
        }
        for sub in cmd.get_subcommands() {
            undocumented(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_flag_and_argument_has_help_text() {
        let mut missing = Vec::new();
        undocumented(&Cli::command(), "paulctl", &mut missing);
        assert!(missing.is_empty(), "without help text: {missing:#?}");
    }

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }
}
