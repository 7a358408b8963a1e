//! `paulctl`: the command line of the PAUL rig.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use clap::Parser as _;
use paul_common::alive::{self, Status};
use paul_common::runner::{self, ServiceArgs};
use paul_common::{Keys, LoadedConfig};
use paul_ctl::cli::{Cli, Cmd, StatusArgs};
use paul_ctl::dataset;
use paul_ctl::sim;
use paul_ctl::up::{up, UpOptions};
use paul_ctl::valves;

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
                eprintln!("paulctl: error: {}", paul_ctl::error_line(&e));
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
            Cmd::Experiment(a) => Ok(paul_lab::experiment::run(a, &loaded).await?),
            Cmd::Calibrate(a) => paul_ctl::calibrate::run(a, &loaded)
                .await
                .map(|()| ExitCode::SUCCESS),
            Cmd::Router(_) => unreachable!("handled before the rig file is read"),
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("paulctl: error: {}", paul_ctl::error_line(&e));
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
