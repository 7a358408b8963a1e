//! The `paul-sim` service: the simulated rig as one process.
//!
//! It runs the emulated bench (the same `paul-logic` controller as the board,
//! behind a pseudo-terminal whose stable symlink is `valves.port` of the rig
//! file, so `paul-valves` cannot tell it from a board), feeds the bench's
//! valve outputs into the arm physics every simulated millisecond, publishes
//! the ground truth on `<ns>/sim/truth` at 125 Hz, and answers fault injection
//! and payload changes on `<ns>/sim/control`.
//!
//! - [`plant`]: the arm as the bench's plant, plus the run-time faults;
//! - [`control`]: applying a `<ns>/sim/control` request (plain, no zenoh).

pub mod control;
pub mod plant;

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

use paul_common::config::SimParams;
use paul_common::msg::{ErrorKind, ErrorReply, SimControl};
use paul_common::runner::UsageError;
use paul_common::{now_ns, Keys, LoadedConfig, RigConfig};
use paul_emulator::{BenchOptions, ControllerConfig, EmulatedBench};

use zenoh::bytes::Encoding;
use zenoh::Wait;

use paul_twin::physics::Arm;
use plant::{ArmPlant, Faults};

/// Period of `<ns>/sim/truth` (wall clock): 125 Hz.
pub const TRUTH_PERIOD: Duration = Duration::from_millis(8);

/// Command-line overrides of the `[sim]` section.
#[derive(Debug, Clone, Default)]
pub struct SimOverrides {
    pub payload_g: Option<f64>,
    pub seed: Option<u64>,
}

/// Why the simulated rig could not start.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error("rig config {file}: field `{field}`: {expected}")]
    Param {
        file: String,
        field: String,
        expected: String,
    },
    #[error("the simulated arm: {0}")]
    Arm(#[from] paul_twin::physics::ArmError),
    #[error("the emulated bench: {0}")]
    Bench(#[from] paul_emulator::EmulatorError),
    #[error("cannot create the folder of the bench link {path}: {source}")]
    Link {
        path: String,
        source: std::io::Error,
    },
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// What `<ns>/sim/info` reports of the config.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    /// Where the emulated bench's pseudo-terminal is linked (`valves.port`).
    pub bench_link: PathBuf,
    pub channels: usize,
    pub time_scale: f64,
    pub sim: Option<SimParams>,
}

/// What `<ns>/sim/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> Summary {
    Summary {
        bench_link: cfg.resolve(&cfg.rig.valves.port),
        channels: cfg.rig.arm.channels(),
        time_scale: cfg.rig.rig.time_scale,
        sim: cfg.rig.sim.clone(),
    }
}

/// The faults, even after a panic elsewhere held the lock: the simulated rig
/// keeps running rather than dying of one bad request.
fn lock(faults: &Mutex<Faults>) -> MutexGuard<'_, Faults> {
    faults
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The `[sim]` parameters with the command-line overrides, validated.
pub fn params(cfg: &LoadedConfig, o: &SimOverrides) -> Result<SimParams, SimError> {
    let mut p = cfg.rig.sim.clone().unwrap_or_default();
    if let Some(g) = o.payload_g {
        p.payload_g = g;
    }
    if let Some(s) = o.seed {
        p.seed = s;
    }
    p.validate(&cfg.rig).map_err(|e| SimError::Param {
        file: cfg.path.display().to_string(),
        field: e.field,
        expected: e.expected,
    })?;
    Ok(p)
}

/// The bench controller's configuration from the rig's safety limits.
pub fn controller_config(rig: &RigConfig) -> ControllerConfig {
    let limits = rig.safety.bench_limits();
    let defaults = BenchOptions::default().controller;
    ControllerConfig {
        channels: rig.arm.channels() as u8,
        limits,
        ..defaults
    }
}

/// Runs the simulated rig until `shutdown` resolves. A bad parameter is a
/// [`UsageError`] (the runner exits with status 2).
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    overrides: SimOverrides,
    shutdown: impl Future<Output = ()>,
) -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let p = params(&config, &overrides).map_err(|e| UsageError(e.to_string()))?;
    let rig = config.rig.clone();
    let keys = Keys::new(rig.rig.namespace.clone());
    let zerr = |e: zenoh::Error| SimError::Zenoh(e.to_string());
    let arm = Arm::new(&p, rig.arm.segments).map_err(SimError::from)?;
    let faults = Arc::new(Mutex::new(Faults::default()));
    let link = config.resolve(&rig.valves.port);
    if let Some(dir) = link.parent() {
        std::fs::create_dir_all(dir).map_err(|source| SimError::Link {
            path: link.display().to_string(),
            source,
        })?;
    }
    let bench = EmulatedBench::start(
        BenchOptions {
            link: Some(link.clone()),
            time_scale: rig.rig.time_scale,
            controller: controller_config(&rig),
            corrupt_rate: 0.0,
            seed: p.seed,
        },
        ArmPlant::new(arm),
    )
    .map_err(SimError::from)?;
    let pty = bench
        .pty_path()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    println!("paul-sim: bench on {pty}, linked at {}", link.display());
    tracing::info!(
        pty = %pty,
        link = %link.display(),
        time_scale = rig.rig.time_scale,
        payload_g = p.payload_g,
        "emulated bench running"
    );
    let bench = Arc::new(bench);

    let control_key = keys.sim_control();
    let bench_c = bench.clone();
    let faults_c = faults.clone();
    let control = session
        .declare_queryable(control_key.clone())
        .callback(move |query| {
            let body = query
                .payload()
                .map(|p| p.to_bytes().into_owned())
                .unwrap_or_default();
            let result = serde_json::from_slice::<SimControl>(&body)
                .map_err(|e| ErrorReply::new(ErrorKind::BadRequest, control::parse_error(&e)))
                .and_then(|req| {
                    let mut plant = bench_c.plant();
                    control::apply(&req, &mut plant, &mut lock(&faults_c))
                });
            let _ = match result {
                Ok(reply) => query
                    .reply(
                        control_key.clone(),
                        serde_json::to_vec(&reply).unwrap_or_default(),
                    )
                    .encoding(Encoding::APPLICATION_JSON)
                    .wait(),
                Err(err) => query
                    .reply_err(serde_json::to_vec(&err).unwrap_or_default())
                    .encoding(Encoding::APPLICATION_JSON)
                    .wait(),
            };
        })
        .await
        .map_err(zerr)?;

    let publisher = session
        .declare_publisher(keys.sim_truth())
        .encoding(Encoding::APPLICATION_JSON)
        .await
        .map_err(zerr)?;
    let mut tick = tokio::time::interval(TRUTH_PERIOD);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            _ = tick.tick() => {
                let truth = {
                    let plant = bench.plant();
                    plant.truth(now_ns(), &lock(&faults))
                };
                if let Ok(body) = serde_json::to_vec(&truth) {
                    if let Err(e) = publisher.put(body).await {
                        tracing::warn!("cannot publish truth: {e}");
                    }
                }
            }
        }
    }
    drop(control);
    drop(publisher);
    if let Ok(bench) = Arc::try_unwrap(bench) {
        bench.stop();
    }
    Ok(())
}
