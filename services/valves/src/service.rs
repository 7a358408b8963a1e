//! The zenoh side of the gateway: `<ns>/valves/command` (queryable),
//! `<ns>/valves/state` (publisher), `<ns>/valves/estop` (subscriber).
//!
//! A request is parsed here ([`crate::request`]), run by the driver thread,
//! and answered when the bench has finished it; every failure is a
//! `reply_err` with `{"error","detail"}`. A request never stops the service.

use std::future::Future;
use std::path::PathBuf;
use std::time::Duration;

use paul_common::msg::ErrorReply;
use paul_common::{Keys, LoadedConfig};
use paul_protocol::{Limits, MAX_CHANNELS, MAX_HEARTBEAT_TIMEOUT_MS};
use zenoh::bytes::Encoding;

use crate::driver::{Baud, Driver, DriverConfig, PortError, Request};
use crate::link::LinkConfig;
use crate::policy::Policy;
use crate::state::{reply_json, state_json};

/// Command-line overrides of `[valves]`.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    pub port: Option<PathBuf>,
    pub baud: Option<u32>,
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

/// Longest a request may take before the gateway answers with an error.
pub const REQUEST_TIMEOUT: Duration = Duration::from_secs(60);

/// Builds the driver's configuration from the rig config.
pub fn driver_config(cfg: &LoadedConfig, o: &Overrides) -> Result<DriverConfig, GatewayError> {
    let rig = &cfg.rig;
    let v = &rig.valves;
    let baud = Baud::new(o.baud.unwrap_or(v.baud))?;
    let port = o.port.clone().unwrap_or_else(|| cfg.resolve(&v.port));
    let policy = Policy::from_config(rig);
    if policy.channels > MAX_CHANNELS {
        return Err(GatewayError::Config {
            field: "arm",
            detail: format!("at most {MAX_CHANNELS} channels, got {}", policy.channels),
        });
    }
    let s = &rig.safety;
    let timeout = u16::try_from(s.heartbeat_timeout_ms).map_err(|_| GatewayError::Config {
        field: "safety.heartbeat_timeout_ms",
        detail: "at most 1000 ms".into(),
    })?;
    // A simulated bench faster than real time counts its heartbeat timeout in
    // simulated ms: beat that much faster, and give it as much simulated
    // slack as the protocol allows, so a busy test machine does not starve it.
    let time_scale = rig.sim.as_ref().map_or(1.0, |sim| sim.time_scale.max(1.0));
    let timeout = ((f64::from(timeout) * time_scale) as u16).min(MAX_HEARTBEAT_TIMEOUT_MS);
    let mut limits = Limits::uniform(s.budget_ms.floor() as u16);
    limits.heartbeat_timeout_ms = timeout;
    limits.deflation_milli = (s.deflation_factor * 1000.0).round() as u16;
    limits.validate().map_err(|e| GatewayError::Config {
        field: "safety",
        detail: e.to_string(),
    })?;
    let heartbeat_ms = ((f64::from(v.heartbeat_ms) / time_scale).floor() as u64).max(1);
    let link = LinkConfig::new(policy.channels as u8, limits, heartbeat_ms);
    Ok(DriverConfig {
        port,
        baud,
        link,
        policy,
    })
}

/// Runs the gateway until `shutdown` resolves; vents the bench on the way out.
pub async fn run(
    session: zenoh::Session,
    keys: Keys,
    config: LoadedConfig,
    overrides: Overrides,
    shutdown: impl Future<Output = ()>,
) -> Result<(), GatewayError> {
    let dcfg = driver_config(&config, &overrides)?;
    let zerr = |e: zenoh::Error| GatewayError::Zenoh(e.to_string());
    tracing::info!(port = %dcfg.port.display(), baud = dcfg.baud.get(), "valve gateway starting");
    let driver = std::sync::Arc::new(Driver::spawn(dcfg).map_err(GatewayError::Thread)?);
    let command_key = keys.valves_command();
    let queryable = session
        .declare_queryable(command_key.clone())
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
    let state = driver.state();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = queryable.recv_async() => {
                let Ok(query) = q else { break };
                let driver = driver.clone();
                let key = command_key.clone();
                tokio::spawn(async move { answer(query, &key, &driver).await });
            }
            s = estop.recv_async() => {
                if s.is_ok() {
                    tracing::warn!("e-stop received: venting every channel and latching");
                    driver.send(Request::EStop);
                }
            }
            _ = tick.tick() => {
                let body = state_json(&state.borrow());
                if let Err(e) = publisher.put(body.to_string()).await {
                    tracing::warn!("cannot publish the valve state: {e}");
                }
            }
        }
    }
    drop(queryable);
    // Vent and stop; requests still waiting get a `stopping` error.
    driver.send(Request::Shutdown);
    if let Ok(d) = std::sync::Arc::try_unwrap(driver) {
        let _ = tokio::task::spawn_blocking(move || d.shutdown()).await;
    }
    Ok(())
}

/// Answers one `<ns>/valves/command` query.
async fn answer(query: zenoh::query::Query, key: &str, driver: &Driver) {
    let payload = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    let result = match crate::request::parse(&payload) {
        Err(e) => Err(ErrorReply::new("bad_request", e.to_string())),
        Ok(cmd) => match tokio::time::timeout(REQUEST_TIMEOUT, driver.command(cmd)).await {
            Ok(Some(Ok(steps))) => Ok(reply_json(&driver.state().borrow(), &steps)),
            Ok(Some(Err(e))) => Err(e),
            Ok(None) => Err(ErrorReply::new(
                "stopping",
                "the gateway is stopping; retry when it is back",
            )),
            Err(_) => Err(ErrorReply::new(
                "timeout",
                format!(
                    "the bench did not finish within {} s; check <ns>/valves/state",
                    REQUEST_TIMEOUT.as_secs()
                ),
            )),
        },
    };
    let sent = match result {
        Ok(body) => {
            query
                .reply(key, body.to_string())
                .encoding(Encoding::APPLICATION_JSON)
                .await
        }
        Err(e) => {
            tracing::info!("valve request refused: {}: {}", e.error, e.detail);
            query
                .reply_err(serde_json::to_string(&e).expect("error serialises"))
                .encoding(Encoding::APPLICATION_JSON)
                .await
        }
    };
    if let Err(e) = sent {
        tracing::warn!("cannot answer a valve request: {e}");
    }
}
