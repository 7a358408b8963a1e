//! Who is alive on the rig, watched rather than polled: a liveliness
//! subscriber (with history, so it sees the tokens already there) follows
//! `<ns>/@alive/<service>/<instance>` as services come and go.
//! [`wait_alive`] waits for a set of services (`paulctl up`);
//! [`require_alive`] refuses, within seconds, a command whose service is not
//! running, naming it and saying how to start it; [`status`] is the rig's
//! status built from them (`paulctl status`).

pub mod status;

use std::collections::BTreeSet;
use std::time::Duration;

use zenoh::sample::SampleKind;

pub use status::{live_services, Entry, Status};

use crate::Keys;

/// How long a command waits to hear of a service it needs before giving up.
pub const REQUIRE_TIMEOUT: Duration = Duration::from_secs(2);

/// A service a command needs is not running.
#[derive(Debug, thiserror::Error)]
pub enum AliveError {
    #[error(
        "paul-{service} is not running on namespace {namespace} (no liveliness token within {secs:.0} s): \
         start the rig with `paulctl up --config <rig file>`, or the one service with \
         `systemctl start paul-{service}` on its machine; `paulctl status` lists who is alive \
         (behind a router, a user not allowed to see or use it is told the same)"
    )]
    NotRunning {
        service: String,
        namespace: String,
        secs: f64,
    },
    #[error(
        "poses need at least {needed} cameras, and only {} of paul-camera is alive on \
         namespace {namespace}: start the others (`paulctl status` lists who is alive)",
        if alive.is_empty() { "none".to_string() } else { alive.join(", ") }
    )]
    TooFewCameras {
        needed: usize,
        alive: Vec<String>,
        namespace: String,
    },
    #[error("service {service} did not come alive within {secs} s")]
    Timeout { service: String, secs: u64 },
    #[error("cannot watch liveliness: {0}")]
    Zenoh(String),
}

/// Follows the live `(service, instance)` pairs of the rig.
pub struct AliveWatch {
    keys: Keys,
    sub: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    live: BTreeSet<(String, String)>,
}

impl AliveWatch {
    /// Subscribes to every liveliness token of the rig's namespace.
    pub async fn new(session: &zenoh::Session, keys: &Keys) -> Result<Self, AliveError> {
        let sub = session
            .liveliness()
            .declare_subscriber(keys.alive_all())
            .history(true)
            .await
            .map_err(|e| AliveError::Zenoh(e.to_string()))?;
        Ok(Self {
            keys: keys.clone(),
            sub,
            live: BTreeSet::new(),
        })
    }

    /// The pairs seen alive so far.
    pub fn live(&self) -> &BTreeSet<(String, String)> {
        &self.live
    }

    /// Waits for the next change; `false` when the subscriber is gone.
    async fn next(&mut self) -> bool {
        let Ok(sample) = self.sub.recv_async().await else {
            return false;
        };
        if let Some(pair) = self.keys.parse_alive(sample.key_expr().as_str()) {
            match sample.kind() {
                SampleKind::Put => {
                    self.live.insert(pair);
                }
                SampleKind::Delete => {
                    self.live.remove(&pair);
                }
            }
        }
        true
    }

    /// Waits until every `expected` service has a live instance, or `timeout`.
    pub async fn until_all(
        &mut self,
        expected: &[String],
        timeout: Duration,
    ) -> Result<Status, AliveError> {
        let namespace = self.keys.namespace().to_string();
        let status = |live: &BTreeSet<(String, String)>| Status::new(&namespace, live, expected);
        let wait = async {
            loop {
                let st = status(&self.live);
                if st.missing().is_empty() {
                    return Some(st);
                }
                if !self.next().await {
                    return None;
                }
            }
        };
        match tokio::time::timeout(timeout, wait).await {
            Ok(Some(st)) => Ok(st),
            _ => Err(AliveError::Timeout {
                service: status(&self.live)
                    .missing()
                    .first()
                    .cloned()
                    .unwrap_or_default(),
                secs: timeout.as_secs(),
            }),
        }
    }
}

/// Waits until every `expected` service is alive (`paulctl up`).
pub async fn wait_alive(
    session: &zenoh::Session,
    keys: &Keys,
    expected: &[String],
    timeout: Duration,
) -> Result<Status, AliveError> {
    AliveWatch::new(session, keys)
        .await?
        .until_all(expected, timeout)
        .await
}

/// Fails within [`REQUIRE_TIMEOUT`] when `service` has no live instance.
pub async fn require_alive(
    session: &zenoh::Session,
    keys: &Keys,
    service: &str,
) -> Result<(), AliveError> {
    let mut watch = AliveWatch::new(session, keys).await?;
    match watch
        .until_all(&[service.to_string()], REQUIRE_TIMEOUT)
        .await
    {
        Ok(_) => Ok(()),
        Err(AliveError::Timeout { .. }) => Err(AliveError::NotRunning {
            service: service.to_string(),
            namespace: keys.namespace().to_string(),
            secs: REQUIRE_TIMEOUT.as_secs_f64(),
        }),
        Err(e) => Err(e),
    }
}

/// Fails within [`REQUIRE_TIMEOUT`] unless `needed` instances of
/// `paul-camera` are alive (triangulated poses need two views).
pub async fn require_cameras(
    session: &zenoh::Session,
    keys: &Keys,
    needed: usize,
) -> Result<(), AliveError> {
    let mut watch = AliveWatch::new(session, keys).await?;
    let cameras = |w: &AliveWatch| -> Vec<String> {
        w.live
            .iter()
            .filter(|(s, _)| s == "camera")
            .map(|(_, i)| i.clone())
            .collect()
    };
    let _ = tokio::time::timeout(REQUIRE_TIMEOUT, async {
        while cameras(&watch).len() < needed && watch.next().await {}
    })
    .await;
    let alive = cameras(&watch);
    if alive.len() >= needed {
        return Ok(());
    }
    Err(AliveError::TooFewCameras {
        needed,
        alive,
        namespace: keys.namespace().to_string(),
    })
}
