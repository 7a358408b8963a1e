//! `paulctl`: the command line of the PAUL rig.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use paul_common::runner::{self, ServiceArgs};
use paul_common::{Keys, LoadedConfig};
use paul_ctl::dataset::{self, DatasetCmd};
use paul_ctl::launcher::{self, LaunchError, LaunchPlan};
use paul_ctl::sim::{self, SimCmd};
use paul_ctl::status::{self, Status};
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
    /// their logs prefixed with their names, stop them all on Ctrl-C/SIGTERM.
    Up(UpArgs),
    /// Which services are alive, per instance (from liveliness tokens).
    Status(StatusArgs),
    /// Inject faults into the simulated rig, change its payload, read its truth.
    Sim(SimArgs),
    /// Generate a dataset from the simulated physics, or summarise dataset files.
    Dataset(DatasetArgs),
    /// Drive the valve bench by hand: inflate, exhaust, set, vent, e-stop, rearm, LED, state.
    Valves(ValvesArgs),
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
    let config = match &cli.cmd {
        Cmd::Up(a) => &a.service.config,
        Cmd::Status(a) => &a.service.config,
        Cmd::Sim(a) => &a.service.config,
        Cmd::Dataset(a) => &a.service.config,
        Cmd::Valves(a) => &a.service.config,
    };
    let loaded = match runner::load_config(config) {
        Ok(c) => c,
        Err(e) => return runner::usage_error("ctl", e),
    };
    let result = rt.block_on(async move {
        match cli.cmd {
            Cmd::Up(a) => up(a, loaded).await,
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
    paul_common::session::open(cfg, "ctl", &args.zenoh)
        .await
        .context("joining the rig's zenoh network")
}

async fn status_cmd(a: StatusArgs, cfg: LoadedConfig) -> anyhow::Result<ExitCode> {
    let session = open_session(&a.service, &cfg).await?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let live = status::live_services(&session, &keys, Duration::from_millis(a.wait_ms))
        .await
        .map_err(|e| anyhow::anyhow!("liveliness query failed: {e}"))?;
    let st = Status::new(keys.namespace(), &live, &cfg.rig.launch.services);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&st)?);
    } else {
        print!("{}", st.table());
    }
    let _ = session.close().await;
    Ok(ExitCode::SUCCESS)
}

async fn up(a: UpArgs, cfg: LoadedConfig) -> anyhow::Result<ExitCode> {
    let bin_dir = match a.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()
            .context("locating paulctl")?
            .parent()
            .context("paulctl has no folder")?
            .to_path_buf(),
    };
    let config = std::path::absolute(&cfg.path).unwrap_or(cfg.path.clone());
    let plan = LaunchPlan {
        config,
        bin_dir,
        services: cfg.rig.launch.services.clone(),
        extra_args: vec![],
        grace: Duration::from_secs(a.grace),
    };
    let shutdown = runner::signal_shutdown();
    let mut rig = match launcher::start(&plan).await {
        Ok(rig) => rig,
        Err(e) => return Ok(failed(e)),
    };
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let session = open_session(&a.service, &cfg).await?;

    // Wait for every service's liveliness, unless one dies or we are stopped first.
    let started = Instant::now();
    let timeout = Duration::from_secs(a.alive_timeout);
    let waited = tokio::select! {
        r = wait_alive(&session, &keys, &plan.services, timeout) => r,
        r = rig.supervise(shutdown.clone().wait()) => r.map(|()| None),
    };
    match waited {
        Ok(Some(st)) => {
            println!(
                "rig {} up in {:.1} s:\n{}",
                cfg.rig.rig.id,
                started.elapsed().as_secs_f64(),
                st.table()
            );
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
        }
        Ok(None) => {} // stopped before it was up
        Err(e) => {
            rig.stop(plan.grace).await;
            return Ok(failed(e));
        }
    }
    let result = if shutdown.is_requested() {
        Ok(())
    } else {
        rig.supervise(shutdown.clone().wait()).await
    };
    let _ = session.close().await;
    let unclean = rig.stop(plan.grace).await;
    if let Err(e) = result {
        return Ok(failed(e));
    }
    if let Some((service, why)) = unclean.first() {
        eprintln!("paulctl: service {service} did not stop cleanly: {why}");
        return Ok(ExitCode::FAILURE);
    }
    println!("rig {} stopped", cfg.rig.rig.id);
    Ok(ExitCode::SUCCESS)
}

/// Polls liveliness until every expected service is alive; a timeout is an
/// error naming the first missing one.
async fn wait_alive(
    session: &zenoh::Session,
    keys: &Keys,
    expected: &[String],
    timeout: Duration,
) -> Result<Option<Status>, LaunchError> {
    let deadline = Instant::now() + timeout;
    loop {
        let live = status::live_services(session, keys, Duration::from_millis(500))
            .await
            .unwrap_or_default();
        let st = Status::new(keys.namespace(), &live, expected);
        let missing = st.missing().first().map(|s| s.to_string());
        match missing {
            None => return Ok(Some(st)),
            Some(service) if Instant::now() >= deadline => {
                return Err(LaunchError::NotAlive {
                    service,
                    secs: timeout.as_secs(),
                })
            }
            Some(_) => tokio::time::sleep(Duration::from_millis(250)).await,
        }
    }
}

fn failed(e: LaunchError) -> ExitCode {
    eprintln!("paulctl: {e}");
    ExitCode::FAILURE
}
