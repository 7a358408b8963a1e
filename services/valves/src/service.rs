//! The zenoh side of the gateway: `<ns>/valves/command` (queryable),
//! `<ns>/valves/state` (publisher: every `valves.state_period_ms`, and at
//! once when the link, a latch, a channel's mode or emptiness changes),
//! `<ns>/valves/estop` (subscriber).
//!
//! A request is parsed here ([`crate::request`]), run by the driver thread,
//! and answered when the bench has finished it; every failure is a
//! `reply_err` with `{"error","detail"}`. A request never stops the service.
//!
//! Whenever the bench link comes up the beacon is lit at the rig file's
//! `beacon.led_rgb` (the bench starts dark).
//!
//! The hold on the valves ([`crate::hold`]) lives here: `hold` and `release`
//! are answered without the bench, a request from anyone but the holder that
//! would actuate is refused with `busy`, and the state carries the hold (and
//! is published at once when a hold is taken, released or lapses). The
//! e-stop never asks the hold.

use std::future::Future;
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use paul_common::config::SafetySection;
use paul_common::msg::{
    ErrorKind, ErrorReply, ValveCommand, ValveReply, ValveRequest, ValveState, HOLD_LEASE_MS,
};
use paul_common::query::reply;
use paul_common::{Keys, LoadedConfig};
use paul_protocol::MAX_HEARTBEAT_TIMEOUT_MS;
use tokio::sync::{Notify, Semaphore};
use tokio::task::JoinSet;
use zenoh::bytes::Encoding;

use crate::driver::{Baud, Driver, DriverConfig, PortError, Request, Snapshot};
use crate::hold::{Hold, Taken};
use crate::link::LinkConfig;
use crate::policy::Policy;
use crate::state::{valve_reply, valve_state};

/// Command-line overrides of `[valves]`.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub port: Option<PathBuf>,
    pub baud: Option<Baud>,
}

/// Why the gateway could not start or run.
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error(transparent)]
    Port(#[from] PortError),
    #[error("rig config: field `{field}`: {detail}")]
    Config { field: &'static str, detail: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("cannot start the serial thread: {0}")]
    Thread(std::io::Error),
}

/// What `<ns>/valves/info` reports of the config.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub port: PathBuf,
    pub baud: Baud,
    pub heartbeat_ms: u32,
    pub state_period_ms: u32,
    pub safety: SafetySection,
}

/// The config summary, overrides applied.
pub fn summary(cfg: &LoadedConfig, o: &Overrides) -> Summary {
    let v = &cfg.rig.valves;
    Summary {
        port: o.port.clone().unwrap_or_else(|| cfg.resolve(&v.port)),
        baud: o.baud.unwrap_or(v.baud),
        heartbeat_ms: v.heartbeat_ms,
        state_period_ms: v.state_period_ms,
        safety: cfg.rig.safety.clone(),
    }
}

/// Longest a request may take before the gateway answers with an error.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(60);

/// Builds the driver's configuration from the rig config.
pub fn driver_config(cfg: &LoadedConfig, o: &Overrides) -> Result<DriverConfig, GatewayError> {
    let rig = &cfg.rig;
    let v = &rig.valves;
    let baud = o.baud.unwrap_or(v.baud);
    let port = o.port.clone().unwrap_or_else(|| cfg.resolve(&v.port));
    let policy = Policy::from_config(rig);
    // A simulated bench faster than real time counts its heartbeat timeout in
    // simulated ms: beat that much faster, and give it as much simulated
    // slack as the protocol allows, so a busy test machine does not starve it.
    let time_scale = rig.rig.time_scale.max(1.0);
    let mut limits = rig.safety.bench_limits();
    limits.heartbeat_timeout_ms = ((f64::from(limits.heartbeat_timeout_ms) * time_scale) as u16)
        .min(MAX_HEARTBEAT_TIMEOUT_MS);
    let heartbeat_ms = ((f64::from(v.heartbeat_ms) / time_scale).floor() as u64).max(1);
    let link = LinkConfig::new(policy.channels() as u8, limits, heartbeat_ms);
    Ok(DriverConfig {
        port,
        baud,
        link,
        policy,
    })
}

/// Most valve requests answered at once; more wait for a slot (the bench
/// runs them one after another anyway).
pub const MAX_PENDING_REQUESTS: usize = 64;

/// Runs the gateway until `shutdown` resolves; vents the bench on the way out.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    overrides: Overrides,
    shutdown: impl Future<Output = ()>,
) -> Result<(), GatewayError> {
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let dcfg = driver_config(&config, &overrides)?;
    let zerr = |e: zenoh::Error| GatewayError::Zenoh(e.to_string());
    tracing::info!(port = %dcfg.port.display(), baud = dcfg.baud.get(), "valve gateway starting");
    let driver = Arc::new(Driver::spawn(dcfg).map_err(GatewayError::Thread)?);
    let queryable = session
        .declare_queryable(keys.valves_command())
        .await
        .map_err(zerr)?;
    let estop = session
        .declare_subscriber(keys.valves_estop())
        .await
        .map_err(zerr)?;
    let publisher = session
        .declare_publisher(keys.valves_state())
        .encoding(Encoding::APPLICATION_JSON)
        .await
        .map_err(zerr)?;
    let period = Duration::from_millis(u64::from(config.rig.valves.state_period_ms.max(5)));
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut state = driver.state();
    // The state last published: a change of phase (link, latch, a channel's
    // mode or emptiness) is published at once, so a client waiting for the
    // bladders to be empty hears of it within one bench report, not a period.
    let mut published = ValveState::default();
    let slots = Arc::new(Semaphore::new(MAX_PENDING_REQUESTS));
    let mut pending = JoinSet::new();
    let gate = Arc::new(Gate::default());
    // The beacon lit at the rig file's brightness whenever the link comes
    // up (the bench starts dark, and after a reset is dark again).
    let led = config.rig.beacon.led_rgb;
    let mut linked = false;
    tokio::pin!(shutdown);
    loop {
        let lapses = gate.hold().expires_at();
        tokio::select! {
            _ = &mut shutdown => break,
            q = queryable.recv_async() => {
                let Ok(query) = q else { break };
                let Ok(slot) = slots.clone().acquire_owned().await else { break };
                let driver = driver.clone();
                let gate = gate.clone();
                pending.spawn(async move {
                    answer(query, &driver, &gate).await;
                    drop(slot);
                });
            }
            // A hold taken or released: publish at once.
            _ = gate.changed.notified() => {
                published = gate.state(&state.borrow().clone());
                publish_state(&publisher, &published).await;
            }
            // A hold not renewed lapses: the valves are free.
            _ = tokio::time::sleep_until(tokio::time::Instant::from_std(
                lapses.unwrap_or_else(Instant::now),
            )), if lapses.is_some() => {
                // (The lock ends with this statement: `gate.state` takes it again.)
                let lapsed = gate.hold().expire(Instant::now());
                if let Some(who) = lapsed {
                    tracing::warn!(holder = %who, "the hold on the valves lapsed (not renewed)");
                    published = gate.state(&state.borrow().clone());
                    publish_state(&publisher, &published).await;
                }
            }
            Some(_) = pending.join_next(), if !pending.is_empty() => {}
            s = estop.recv_async() => {
                if s.is_ok() {
                    tracing::warn!("e-stop received: venting every channel and latching");
                    driver.send(Request::EStop);
                }
            }
            changed = state.changed() => {
                if changed.is_err() {
                    break;
                }
                // A copy, built outside the watch's lock: the serial thread
                // (real-time) waits for that lock to publish.
                let snap = state.borrow_and_update().clone();
                let now = gate.state(&snap);
                if now.connected && !linked {
                    let driver = driver.clone();
                    pending.spawn(async move { light(&driver, led).await });
                }
                linked = now.connected;
                if now.phase_differs(&published) || holder_differs(&now, &published) {
                    publish_state(&publisher, &now).await;
                    published = now;
                }
            }
            _ = tick.tick() => {
                let snap = state.borrow().clone();
                published = gate.state(&snap);
                publish_state(&publisher, &published).await;
            }
        }
    }
    drop(queryable);
    // Vent and stop; requests still waiting get a `stopping` error.
    driver.send(Request::Shutdown);
    while pending.join_next().await.is_some() {}
    if let Ok(d) = Arc::try_unwrap(driver) {
        let _ = tokio::task::spawn_blocking(move || d.shutdown()).await;
    }
    Ok(())
}

/// Lights the beacon at `rgb`, saying so in the log, or why not.
async fn light(driver: &Driver, rgb: [u8; 3]) {
    match driver.command(ValveCommand::Led { rgb }).await {
        Some(Ok(_)) => tracing::info!(?rgb, "bench link up: beacon lit (beacon.led_rgb)"),
        Some(Err(e)) => tracing::warn!("bench link up, but the beacon cannot be lit: {}", e.detail),
        None => {
            tracing::warn!("bench link up, but the beacon cannot be lit: the gateway is stopping")
        }
    }
}

async fn publish_state(publisher: &zenoh::pubsub::Publisher<'_>, state: &ValveState) {
    let body = serde_json::to_vec(state).unwrap_or_default();
    if let Err(e) = publisher.put(body).await {
        tracing::warn!("cannot publish the valve state: {e}");
    }
}

/// The hold, shared by the requests being answered and the main loop.
#[derive(Default)]
struct Gate {
    hold: Mutex<Hold>,
    /// A hold was taken or released: publish the state now.
    changed: Notify,
}

impl Gate {
    fn hold(&self) -> MutexGuard<'_, Hold> {
        self.hold.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The valve state with its hold.
    fn state(&self, snap: &Snapshot) -> ValveState {
        let mut s = valve_state(snap);
        s.hold = self.hold().state(Instant::now());
        s
    }

    /// A success reply with the state and its hold.
    fn reply(&self, snap: &Snapshot, steps: Vec<paul_common::msg::ValveStep>) -> ValveReply {
        let mut r = valve_reply(snap, steps);
        r.state.hold = self.hold().state(Instant::now());
        r
    }

    /// Takes, renews or releases the hold for `holder`.
    fn hold_op(&self, holder: &str, cmd: &ValveCommand) -> Result<(), ErrorReply> {
        let now = Instant::now();
        let done = match cmd {
            ValveCommand::Hold { what, lease_ms } => {
                let lease = Duration::from_secs_f64(lease_ms.unwrap_or(HOLD_LEASE_MS) / 1e3);
                self.hold()
                    .take(holder, what, lease, now, paul_common::now_ns())
                    .map(|t| {
                        let new = t == Taken::New;
                        if new {
                            tracing::info!(holder, what = %what, "the valves are held");
                        }
                        new
                    })
            }
            _ => self.hold().release(holder, now).inspect(|&ended| {
                if ended {
                    tracing::info!(holder, "the valves are free (released)");
                }
            }),
        };
        match done {
            Ok(changed) => {
                if changed {
                    self.changed.notify_one();
                }
                Ok(())
            }
            Err(why) => Err(ErrorReply::new(ErrorKind::Busy, why)),
        }
    }
}

/// Whether the published hold changed holder (not how long it has left).
fn holder_differs(a: &ValveState, b: &ValveState) -> bool {
    let who = |s: &ValveState| s.hold.as_ref().map(|h| (h.holder.clone(), h.since_ns));
    who(a) != who(b)
}

/// Answers one `<ns>/valves/command` query.
async fn answer(query: zenoh::query::Query, driver: &Driver, gate: &Gate) {
    let payload = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let result = match crate::request::parse(&payload) {
        Err(e) => Err(ErrorReply::bad_request(e.to_string())),
        Ok(ValveRequest {
            command: cmd @ (ValveCommand::Hold { .. } | ValveCommand::Release),
            holder,
        }) => match holder {
            // The parser demands a holder for these.
            None => Err(ErrorReply::bad_request("field `holder`: missing")),
            Some(holder) => gate.hold_op(&holder, &cmd).map(|()| {
                let snap = driver.state().borrow().clone();
                gate.reply(&snap, Vec::new())
            }),
        },
        Ok(ValveRequest { command, holder }) => {
            let refused = gate
                .hold()
                .check(holder.as_deref(), &command, Instant::now());
            match refused {
                Err(why) => Err(ErrorReply::new(ErrorKind::Busy, why)),
                Ok(()) => run_command(command, driver, gate).await,
            }
        }
    };
    reply(&query, result).await;
}

/// Runs one actuation request on the bench.
async fn run_command(
    cmd: ValveCommand,
    driver: &Driver,
    gate: &Gate,
) -> Result<ValveReply, ErrorReply> {
    match tokio::time::timeout(REQUEST_TIMEOUT, driver.command(cmd)).await {
        Ok(Some(Ok(steps))) => {
            let snap = driver.state().borrow().clone();
            Ok(gate.reply(&snap, steps))
        }
        Ok(Some(Err(e))) => Err(e),
        Ok(None) => Err(ErrorReply::new(
            ErrorKind::Stopping,
            "the gateway is stopping; retry when it is back",
        )),
        Err(_) => Err(ErrorReply::new(
            ErrorKind::Timeout,
            format!(
                "the bench did not finish within {} s; check <ns>/valves/state",
                REQUEST_TIMEOUT.as_secs()
            ),
        )),
    }
}
