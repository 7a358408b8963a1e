//! The small service runner every binary uses.
//!
//! It does what each process of the rig needs before and around its own job:
//! tracing logs (human on a terminal, plain lines under systemd or a
//! launcher), the rig config, the zenoh session, the liveliness token
//! `<ns>/@alive/<service>/<instance>`, the `<ns>/<service>/info` queryable,
//! systemd readiness and watchdog notifications (Type=notify), and a graceful
//! shutdown on SIGINT/SIGTERM handed to the service as a future. Start-up
//! errors (bad config, port in use) print one line and exit with status 2.

mod quiet;

use std::future::Future;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::watch;
use zenoh::Wait;

use crate::config::{LoadedConfig, RigConfig};
use crate::keys::Keys;
use crate::msg::ServiceInfo;
use crate::session::{self, ZenohArgs};

/// Exit status for a start-up error (bad config, port in use).
pub const EXIT_USAGE: u8 = 2;
/// Exit status for a failure while running.
pub const EXIT_FAILURE: u8 = 1;

/// Arguments every service binary takes.
#[derive(Debug, Clone, clap::Args)]
pub struct ServiceArgs {
    /// Rig config file (TOML, see deploy/sim.toml).
    #[arg(
        short = 'c',
        long,
        env = "PAUL_CONFIG",
        default_value = "deploy/sim.toml",
        global = true
    )]
    pub config: PathBuf,
    /// Instance name in the liveliness token (default: the host name).
    #[arg(long, env = "PAUL_INSTANCE", global = true)]
    pub instance: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
}

/// A shutdown signal that can be awaited from many places.
#[derive(Debug, Clone)]
pub struct Shutdown(watch::Receiver<bool>);

impl Shutdown {
    /// A shutdown that fires when `trigger` is used (for tests and launchers).
    pub fn new() -> (ShutdownTrigger, Shutdown) {
        let (tx, rx) = watch::channel(false);
        (ShutdownTrigger(tx), Shutdown(rx))
    }

    /// Resolves once shutdown is requested.
    pub async fn wait(mut self) {
        let _ = self.0.wait_for(|v| *v).await;
    }

    /// Whether shutdown has been requested.
    pub fn is_requested(&self) -> bool {
        *self.0.borrow()
    }
}

/// Fires a [`Shutdown`].
#[derive(Debug, Clone)]
pub struct ShutdownTrigger(watch::Sender<bool>);

impl ShutdownTrigger {
    pub fn fire(&self) {
        let _ = self.0.send(true);
    }
}

/// What a service's body gets from the runner.
pub struct Context {
    pub service: &'static str,
    pub instance: String,
    pub config: LoadedConfig,
    pub keys: Keys,
    pub session: zenoh::Session,
    pub shutdown: Shutdown,
    /// `<ns>/<service>/info`, which the runner answers unless the service
    /// takes it over.
    pub info: OwnInfo,
}

/// The runner's `<ns>/<service>/info` answer. A service whose info carries
/// more than the config summary (the solver's table) calls [`OwnInfo::take`]
/// and answers the key itself, including this; one answer per query.
pub struct OwnInfo {
    info: ServiceInfo,
    taken: Arc<AtomicBool>,
}

impl OwnInfo {
    /// Stops the runner's answers and hands over what it would have said.
    pub fn take(self) -> ServiceInfo {
        self.taken.store(true, Ordering::SeqCst);
        self.info
    }
}

impl Context {
    pub fn rig(&self) -> &RigConfig {
        &self.config.rig
    }
}

/// The error type a service body returns.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A start-up error found by a service body (a bad option or parameter): the
/// runner prints it as one line and exits with status 2, like a config error.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Sets up logging: human format on a terminal, plain lines otherwise (journald
/// and `paulctl up` add their own time and name). `PAUL_LOG` or `RUST_LOG` set
/// the filter (default `info`).
pub fn init_logging() {
    use tracing_subscriber::filter::FilterExt as _;
    use tracing_subscriber::EnvFilter;
    let filter = std::env::var("PAUL_LOG")
        .ok()
        .or_else(|| std::env::var("RUST_LOG").ok())
        .unwrap_or_else(|| {
            "info,zenoh=warn,zenoh_transport=warn,zenoh::net::runtime::orchestrator=error,zenoh_transport::unicast::establishment=off".into()
        });
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::util::SubscriberInitExt as _;
    use tracing_subscriber::Layer as _;
    let terminal = std::io::stderr().is_terminal();
    let fmt = tracing_subscriber::fmt::layer().with_writer(std::io::stderr);
    let fmt = if terminal {
        fmt.boxed()
    } else {
        fmt.with_ansi(false)
            .without_time()
            .with_target(false)
            .boxed()
    };
    // zenoh's reasons for a failed connection are caught whatever the filter
    // shows (session::reason), to be reported with the failure.
    let _ = tracing_subscriber::registry()
        .with(fmt.with_filter(EnvFilter::new(filter).and(quiet::Quiet)))
        .with(crate::session::reason::Catch.with_filter(crate::session::reason::filter()))
        .try_init();
}

/// The program name a service's messages are signed with: `paul-<service>`.
pub fn program_name(service: &str) -> String {
    format!("paul-{service}")
}

/// Prints a start-up error as one line, signed `program`, and returns exit
/// status 2.
pub fn usage_error(program: &str, err: impl std::fmt::Display) -> ExitCode {
    eprintln!("{program}: error: {err}");
    ExitCode::from(EXIT_USAGE)
}

/// Loads the rig config or explains why not.
pub fn load_config(path: &std::path::Path) -> Result<LoadedConfig, crate::config::ConfigError> {
    RigConfig::load(path)
}

/// Default instance name: the host name.
pub fn default_instance() -> String {
    let name = nix::unistd::gethostname()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let clean: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if clean.is_empty() {
        "local".into()
    } else {
        clean
    }
}

/// Runs a service binary: config, zenoh, liveliness, info, signals, then `body`.
///
/// `summary` picks what `<ns>/<service>/info` reports of the config. The body
/// gets a [`Context`] and must return when `ctx.shutdown` resolves.
pub fn run_service<S, T, F, Fut, E>(
    service: &'static str,
    args: ServiceArgs,
    summary: S,
    body: F,
) -> ExitCode
where
    S: FnOnce(&LoadedConfig) -> T,
    T: serde::Serialize,
    F: FnOnce(Context) -> Fut,
    Fut: Future<Output = Result<(), E>>,
    E: Into<BoxError>,
{
    init_logging();
    let program = program_name(service);
    let config = match load_config(&args.config) {
        Ok(c) => c,
        Err(e) => return usage_error(&program, e),
    };
    let rt = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => return usage_error(&program, format!("cannot start the async runtime: {e}")),
    };
    let code = rt.block_on(async move {
        // Signals first: once the liveliness token is out, a launcher may
        // stop us at any moment, and SIGTERM must then mean a clean stop.
        let shutdown = signal_shutdown();
        let session =
            match session::open(&config, session::Participant::Service(service), &args.zenoh).await
            {
                Ok(s) => s,
                Err(e) => return usage_error(&program, e),
            };
        let keys = Keys::new(config.rig.rig.namespace.clone());
        let instance = args.instance.clone().unwrap_or_else(default_instance);
        let token = match session
            .liveliness()
            .declare_token(keys.alive(service, &instance))
            .await
        {
            Ok(t) => t,
            Err(e) => return usage_error(&program, format!("cannot declare liveliness: {e}")),
        };
        let info = ServiceInfo {
            service: service.to_string(),
            instance: instance.clone(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            namespace: keys.namespace().to_string(),
            rig: config.rig.rig.id.clone(),
            config: serde_json::to_value(summary(&config)).unwrap_or_default(),
        };
        let taken = Arc::new(AtomicBool::new(false));
        let info_queryable = match serve_info(&session, &keys, info.clone(), taken.clone()).await {
            Ok(q) => q,
            Err(e) => return usage_error(&program, format!("cannot declare info queryable: {e}")),
        };

        let watchdog = spawn_watchdog();
        let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
        tracing::info!(
            service,
            instance = %instance,
            config = %config.path.display(),
            "paul-{service} running"
        );

        let ctx = Context {
            service,
            instance,
            config,
            keys,
            session: session.clone(),
            shutdown,
            info: OwnInfo { info, taken },
        };
        let result = body(ctx).await.map_err(Into::into);
        let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Stopping]);
        if let Some(w) = watchdog {
            w.abort();
        }
        drop(info_queryable);
        let _ = token.undeclare().await;
        let _ = tokio::time::timeout(Duration::from_secs(2), session.close()).await;
        match result {
            Ok(()) => {
                tracing::info!(service, "paul-{service} stopped");
                ExitCode::SUCCESS
            }
            Err(e) if e.downcast_ref::<UsageError>().is_some() => usage_error(&program, e),
            Err(e) => {
                tracing::error!(service, "paul-{service} failed: {e}");
                eprintln!("paul-{service}: error: {e}");
                ExitCode::from(EXIT_FAILURE)
            }
        }
    });
    // A blocking job still running (a model fit) must not hold the exit:
    // the service has stopped, its work is abandoned.
    rt.shutdown_timeout(Duration::from_millis(200));
    code
}

/// Declares `<ns>/<service>/info`, answering with `info` as JSON until
/// `taken` is set.
async fn serve_info(
    session: &zenoh::Session,
    keys: &Keys,
    info: ServiceInfo,
    taken: Arc<AtomicBool>,
) -> zenoh::Result<zenoh::query::Queryable<()>> {
    let key = keys.service_info(&info.service);
    let body = serde_json::to_vec(&info).unwrap_or_default();
    session
        .declare_queryable(key.clone())
        .callback(move |query| {
            if taken.load(Ordering::SeqCst) {
                return;
            }
            let _ = query
                .reply(key.clone(), body.clone())
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .wait();
        })
        .await
}

/// A [`Shutdown`] that fires on the first SIGINT or SIGTERM (call inside a
/// tokio runtime).
pub fn signal_shutdown() -> Shutdown {
    let (trigger, shutdown) = Shutdown::new();
    tokio::spawn(forward_signals(trigger));
    shutdown
}

/// Fires `trigger` on the first SIGINT or SIGTERM.
async fn forward_signals(trigger: ShutdownTrigger) {
    use tokio::signal::unix::{signal, SignalKind};
    let (Ok(mut term), Ok(mut int)) = (
        signal(SignalKind::terminate()),
        signal(SignalKind::interrupt()),
    ) else {
        tracing::warn!("cannot install signal handlers; stop with SIGKILL");
        return;
    };
    tokio::select! {
        _ = term.recv() => tracing::info!("SIGTERM: shutting down"),
        _ = int.recv() => tracing::info!("SIGINT: shutting down"),
    }
    trigger.fire();
}

/// The systemd watchdog interval, when one is set for this process:
/// `WATCHDOG_USEC`, and `WATCHDOG_PID` absent or ours (sd_watchdog_enabled(3)).
pub fn watchdog_interval() -> Option<Duration> {
    let usec: u64 = std::env::var("WATCHDOG_USEC").ok()?.parse().ok()?;
    if let Ok(pid) = std::env::var("WATCHDOG_PID") {
        if pid.parse::<u32>().ok()? != std::process::id() {
            return None;
        }
    }
    (usec > 0).then(|| Duration::from_micros(usec))
}

/// Pings the systemd watchdog at half its interval, when one is set.
fn spawn_watchdog() -> Option<tokio::task::JoinHandle<()>> {
    let period = watchdog_interval()? / 2;
    Some(tokio::spawn(async move {
        let mut tick = tokio::time::interval(period);
        loop {
            tick.tick().await;
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Watchdog]);
        }
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn shutdown_fires_for_every_clone() {
        let (trigger, shutdown) = Shutdown::new();
        let a = shutdown.clone();
        assert!(!a.is_requested());
        trigger.fire();
        tokio::time::timeout(Duration::from_secs(1), a.wait())
            .await
            .unwrap();
        assert!(shutdown.is_requested());
    }

    #[test]
    fn default_instance_is_a_plain_name() {
        let n = default_instance();
        assert!(!n.is_empty());
        assert!(n
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_'));
    }
}
