//! Test support: an emulated bench on a real pty, the gateway running in
//! process (or as a child process) on loopback zenoh with free ports and no
//! multicast, and a client session.

#![allow(dead_code)]

use std::path::PathBuf;
use std::time::{Duration, Instant};

use paul_common::runner::{Shutdown, ShutdownTrigger};
use paul_common::session::{self, ZenohArgs};
use paul_common::{Keys, LoadedConfig, RigConfig};
use paul_emulator::{BenchOptions, EmulatedBench, RecordingPlant};
use serde_json::Value;

pub use paul_testkit::free_port;

/// A bench, a rig config naming its link, and a client session.
pub struct Rig {
    pub dir: tempfile::TempDir,
    pub bench: EmulatedBench<RecordingPlant>,
    pub config: LoadedConfig,
    pub link: PathBuf,
    pub keys: Keys,
    pub client: zenoh::Session,
    gateway: Option<(ShutdownTrigger, tokio::task::JoinHandle<()>)>,
}

/// Writes a rig file for a bench at `link`, the gateway listening on `port`.
pub fn rig_config(dir: &std::path::Path, link: &std::path::Path, port: u16) -> LoadedConfig {
    rig_config_with(dir, link, port, 50)
}

/// As [`rig_config`], with the gateway's heartbeat period.
pub fn rig_config_with(
    dir: &std::path::Path,
    link: &std::path::Path,
    port: u16,
    heartbeat_ms: u32,
) -> LoadedConfig {
    let text = format!(
        r#"
[rig]
id = "test"
namespace = "t{port}"
[zenoh]
mode = "peer"
multicast_scouting = false
connect = []
[zenoh.listen]
valves = "tcp/127.0.0.1:{port}"
[valves]
port = "{}"
baud = 115200
heartbeat_ms = {heartbeat_ms}
state_period_ms = 50
"#,
        link.display()
    );
    let path = dir.join("rig.toml");
    std::fs::write(&path, text).unwrap();
    RigConfig::load(&path).unwrap()
}

impl Rig {
    /// A bench with `options` (its link is set here).
    pub async fn new(options: BenchOptions) -> Rig {
        Self::with_heartbeat(options, 50).await
    }

    /// A bench with `options`, the gateway heartbeating every `heartbeat_ms`.
    pub async fn with_heartbeat(mut options: BenchOptions, heartbeat_ms: u32) -> Rig {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("bench");
        options.link = Some(link.clone());
        let bench = EmulatedBench::start(options, RecordingPlant::paul()).unwrap();
        let port = free_port();
        let config = rig_config_with(dir.path(), &link, port, heartbeat_ms);
        let keys = Keys::new(config.rig.rig.namespace.clone());
        let client = session::open(&config, session::Participant::Tool, &ZenohArgs::default())
            .await
            .unwrap();
        Rig {
            dir,
            bench,
            config,
            link,
            keys,
            client,
            gateway: None,
        }
    }

    /// Starts the gateway library in this process.
    pub async fn start_gateway(&mut self) {
        let session = session::open(
            &self.config,
            session::Participant::Service("valves"),
            &ZenohArgs::default(),
        )
        .await
        .unwrap();
        let (trigger, shutdown) = Shutdown::new();
        let config = self.config.clone();
        let task = tokio::spawn(async move {
            paul_valves::run(
                config,
                session.clone(),
                paul_valves::Overrides::default(),
                shutdown.wait(),
            )
            .await
            .unwrap();
            let _ = session.close().await;
        });
        self.gateway = Some((trigger, task));
        self.wait_state(Duration::from_secs(15), |s| s["connected"] == true)
            .await
            .expect("the gateway connects to the bench");
    }

    pub async fn stop_gateway(&mut self) {
        if let Some((trigger, task)) = self.gateway.take() {
            trigger.fire();
            let _ = tokio::time::timeout(Duration::from_secs(5), task).await;
        }
    }

    /// Sends a command; `Ok(reply)` or `Err(error body)`.
    pub async fn command(&self, body: &str) -> Result<Value, Value> {
        let replies = self
            .client
            .get(self.keys.valves_command())
            .payload(body.to_string())
            .timeout(Duration::from_secs(60))
            .await
            .unwrap();
        let reply = replies
            .recv_async()
            .await
            .expect("the gateway answers every request");
        match reply.result() {
            Ok(s) => Ok(serde_json::from_slice(&s.payload().to_bytes()).unwrap()),
            Err(e) => Err(serde_json::from_slice(&e.payload().to_bytes()).unwrap()),
        }
    }

    /// Waits for a published state that satisfies `pred`.
    pub async fn wait_state(
        &self,
        timeout: Duration,
        pred: impl Fn(&Value) -> bool,
    ) -> Option<Value> {
        let sub = self
            .client
            .declare_subscriber(self.keys.valves_state())
            .await
            .unwrap();
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            let s = tokio::time::timeout(left, sub.recv_async())
                .await
                .ok()?
                .ok()?;
            let v: Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            if pred(&v) {
                return Some(v);
            }
        }
    }
}

/// min / median / p95 / max of `xs`, printed.
pub fn print_distribution(what: &str, xs: &mut [f64]) -> [f64; 4] {
    xs.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |p: f64| xs[((xs.len() - 1) as f64 * p).round() as usize];
    let d = [xs[0], q(0.5), q(0.95), xs[xs.len() - 1]];
    println!(
        "{what} over {} commands: min {:+.2} ms, median {:+.2} ms, p95 {:+.2} ms, max {:+.2} ms",
        xs.len(),
        d[0],
        d[1],
        d[2],
        d[3]
    );
    d
}
