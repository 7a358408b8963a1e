//! The `paul-viz` process: binds the Foxglove WebSocket server, subscribes
//! the rig's keys over zenoh and streams what they become to every client.
//!
//! zenoh callbacks only parse and queue (a bounded queue, dropping when full,
//! so a slow viewer never slows the rig); one task turns the queue into
//! Foxglove messages through [`SceneBuilder`], the same code the recorder
//! uses. Each client has its own bounded backlog in the SDK's server: a client
//! that never reads loses its oldest messages (or, past the control queue, its
//! connection) without slowing the others.

use std::collections::BTreeMap;
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use foxglove::schemas::{
    CameraCalibration, CompressedImage, FrameTransforms, ImageAnnotations, PoseInFrame, SceneUpdate,
};
use foxglove::websocket::Status;
use foxglove::{Channel, ChannelBuilder, RawChannel, Schema, WebSocketServer};
use paul_common::dataset::JsonMessage;
use paul_common::msg::{
    BeaconPose, CameraBlobs, CameraImageMeta, CampaignProgress, SimTruth, ValveState,
};
use paul_common::scene::{self, SceneBuilder, SceneMessage, SceneOutput};
use paul_common::{now_ns, Keys, LoadedConfig};
use serde::Serialize;
use tokio::sync::mpsc;

use crate::health::{status_line, Health};
use crate::throttle::Throttle;

/// Messages queued between zenoh and the streaming task; more are dropped.
const QUEUE: usize = 512;
/// Messages each client may have waiting in the server before the oldest go.
pub const CLIENT_BACKLOG: usize = 64;
/// How often health is re-checked and published.
const HEALTH_PERIOD: Duration = Duration::from_millis(500);
/// How often the statistics are logged.
const STATS_PERIOD: Duration = Duration::from_secs(10);
/// The status message's id (replaced, not stacked, as health changes).
const STATUS_ID: &str = "rig-health";
/// How often a standing problem is said again, for clients that came later.
const STATUS_REPEAT: Duration = Duration::from_secs(3);

/// Why the viewer stopped.
#[derive(Debug, thiserror::Error)]
pub enum VizError {
    /// The WebSocket port could not be bound (in use, or not allowed).
    #[error("cannot serve Foxglove on {host}:{port}: {detail}")]
    Bind {
        host: String,
        port: u16,
        detail: String,
    },
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// What the viewer runs with, from the rig file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    pub host: String,
    pub port: u16,
    pub scene_hz: f64,
    pub cameras: Vec<String>,
    /// Services whose absence the status message reports.
    pub expected: Vec<String>,
    pub calibration_file: Option<String>,
}

impl Settings {
    pub fn from_config(cfg: &LoadedConfig) -> Self {
        let expected = match &cfg.rig.launch.services {
            Some(list) => list.iter().filter(|s| *s != "viz").cloned().collect(),
            None => {
                let mut all = Vec::new();
                if cfg.rig.sim.is_some() {
                    all.push("sim".to_owned());
                }
                all.extend(
                    ["valves", "camera", "triangulator", "recorder", "solver"].map(String::from),
                );
                all
            }
        };
        Self {
            host: cfg.rig.viz.host.clone(),
            port: cfg.rig.viz.port,
            scene_hz: cfg.rig.viz.scene_hz,
            cameras: cfg.rig.cameras.iter().map(|c| c.name.clone()).collect(),
            expected,
            calibration_file: cfg
                .rig
                .calibration
                .file
                .as_ref()
                .map(|f| cfg.resolve(f).display().to_string()),
        }
    }
}

/// What `<ns>/viz/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> Settings {
    Settings::from_config(cfg)
}

/// One message from zenoh, parsed.
enum Input {
    Truth(SimTruth),
    Pose(BeaconPose, Vec<u8>),
    Blobs(CameraBlobs),
    Image {
        cam: String,
        stamp_ns: u64,
        jpeg: Vec<u8>,
    },
    Valves(Vec<u8>),
    Progress(Vec<u8>),
    Alive {
        key: String,
        up: bool,
    },
}

/// A JSON channel whose schema comes from a [`JsonMessage`], or a permissive
/// one.
fn json_channel(topic: &str, schema: Option<(String, String)>) -> Option<Arc<RawChannel>> {
    let (name, text) =
        schema.unwrap_or_else(|| ("paul.Json".into(), r#"{"type":"object"}"#.into()));
    ChannelBuilder::new(topic)
        .message_encoding("json")
        .schema(Schema::new(name, "jsonschema", text.into_bytes()))
        .build_raw()
        .map_err(|e| tracing::warn!(topic, "cannot open channel: {e}"))
        .ok()
}

fn schema_of<T: JsonMessage>() -> Option<(String, String)> {
    Some((T::SCHEMA_NAME.to_owned(), T::json_schema().to_string()))
}

/// Every channel the viewer logs to.
struct Channels {
    scene: Channel<SceneUpdate>,
    pose: Channel<PoseInFrame>,
    transforms: Channel<FrameTransforms>,
    calibrations: BTreeMap<String, Channel<CameraCalibration>>,
    annotations: BTreeMap<String, Channel<ImageAnnotations>>,
    images: BTreeMap<String, Channel<CompressedImage>>,
    beacon: Option<Arc<RawChannel>>,
    valves: Option<Arc<RawChannel>>,
    progress: Option<Arc<RawChannel>>,
    health: Option<Arc<RawChannel>>,
}

impl Channels {
    fn new(keys: &Keys, builder: &SceneBuilder, cameras: &[String]) -> Self {
        let topics = builder.topics();
        let per_cam = |f: &dyn Fn(&str) -> String| -> Vec<(String, String)> {
            cameras.iter().map(|c| (c.clone(), f(c))).collect()
        };
        Self {
            scene: Channel::new(&topics.scene),
            pose: Channel::new(&topics.pose),
            transforms: Channel::new(&topics.transforms),
            calibrations: per_cam(&|c| topics.calibration(c))
                .into_iter()
                .map(|(c, t)| (c, Channel::new(t)))
                .collect(),
            annotations: per_cam(&|c| topics.annotations(c))
                .into_iter()
                .map(|(c, t)| (c, Channel::new(t)))
                .collect(),
            images: per_cam(&|c| keys.camera_image(c))
                .into_iter()
                .map(|(c, t)| (c, Channel::new(t)))
                .collect(),
            beacon: json_channel(&keys.beacon_pose(), None),
            valves: json_channel(&keys.valves_state(), schema_of::<ValveState>()),
            progress: json_channel(&keys.recorder_progress(), None),
            health: json_channel(&format!("{}/viz/health", keys.namespace()), None),
        }
    }

    fn log(&self, out: &SceneOutput) {
        let t = out.stamp_ns;
        match &out.message {
            SceneMessage::Scene(m) => self.scene.log_with_time(m, t),
            SceneMessage::Pose(m) => self.pose.log_with_time(m, t),
            SceneMessage::Transforms(m) => self.transforms.log_with_time(m, t),
            SceneMessage::Annotations(m) => {
                if let Some(c) = self.annotations.values().find(|c| c.topic() == out.topic) {
                    c.log_with_time(m, t);
                }
            }
            SceneMessage::Calibration(m) => {
                if let Some(c) = self.calibrations.get(&m.frame_id) {
                    c.log_with_time(m, t);
                }
            }
        }
    }
}

/// Counters for the log and the closing note.
#[derive(Debug, Default)]
struct Stats {
    truths: u64,
    scenes: u64,
    poses: u64,
    blobs: u64,
    images: u64,
    image_bytes: u64,
}

/// Serves until `shutdown` resolves.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    shutdown: impl Future<Output = ()>,
) -> Result<(), VizError> {
    let settings = Settings::from_config(&config);
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let (mut builder, calib_problem) = SceneBuilder::from_config(&config);
    if let Some(p) = &calib_problem {
        tracing::warn!("no camera frames in the scene: {p}");
    }

    let server = WebSocketServer::new()
        .name(format!("paul-viz {}", keys.namespace()))
        .bind(settings.host.clone(), settings.port)
        .message_backlog_size(CLIENT_BACKLOG)
        .start()
        .await
        .map_err(|e| VizError::Bind {
            host: settings.host.clone(),
            port: settings.port,
            detail: paul_common::one_line(&match e {
                foxglove::FoxgloveError::Bind(io) => io.to_string(),
                other => other.to_string(),
            }),
        })?;
    tracing::info!(
        "Foxglove WebSocket on ws://{}:{} (open Foxglove, Open connection, Foxglove WebSocket)",
        settings.host,
        server.port()
    );

    let channels = Channels::new(&keys, &builder, &settings.cameras);
    let (tx, mut rx) = mpsc::channel::<Input>(QUEUE);
    let subs = subscribe(&session, &keys, &settings.cameras, tx).await?;

    let mut streams = vec![keys.beacon_pose(), keys.valves_state()];
    if config.rig.sim.is_some() {
        streams.push(keys.sim_truth());
    }
    let mut health = Health::new(settings.expected.clone(), streams, now_ns());
    let mut last_status: Option<String> = None;
    let mut status_at = std::time::Instant::now();
    let mut throttle = Throttle::per_second(settings.scene_hz);
    let mut stats = Stats::default();
    let mut health_tick = tokio::time::interval(HEALTH_PERIOD);
    let mut stats_tick = tokio::time::interval(STATS_PERIOD);
    stats_tick.tick().await;
    tokio::pin!(shutdown);

    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            input = rx.recv() => {
                let Some(input) = input else { break };
                handle(input, &keys, &mut builder, &channels, &mut health, &mut throttle, &mut stats);
            }
            _ = health_tick.tick() => {
                let now = now_ns();
                let report = health.report(now);
                log_json(&channels.health, &report, now);
                let line = status_line(&report);
                let changed = line != last_status;
                // Repeated while it holds, so a client that connects later
                // sees it too (same id: Foxglove replaces, not stacks).
                let repeat = line.is_some() && status_at.elapsed() >= STATUS_REPEAT;
                if changed || repeat {
                    match &line {
                        Some(text) => {
                            if changed {
                                tracing::warn!("rig: {text}");
                            }
                            server.publish_status(Status::warning(text.clone()).with_id(STATUS_ID));
                        }
                        None => {
                            tracing::info!("rig: every service up");
                            server.remove_status(vec![STATUS_ID.to_owned()]);
                        }
                    }
                    status_at = std::time::Instant::now();
                    last_status = line;
                }
            }
            _ = stats_tick.tick() => {
                tracing::info!(
                    clients = server.client_count(),
                    truths = stats.truths,
                    scenes = stats.scenes,
                    poses = stats.poses,
                    blobs = stats.blobs,
                    images = stats.images,
                    image_mb = stats.image_bytes as f64 / 1e6,
                    "streamed"
                );
            }
        }
    }
    drop(subs);
    let _ = tokio::time::timeout(Duration::from_secs(2), server.stop().wait()).await;
    Ok(())
}

fn log_json<T: Serialize>(channel: &Option<Arc<RawChannel>>, msg: &T, stamp_ns: u64) {
    if let (Some(c), Ok(bytes)) = (channel, serde_json::to_vec(msg)) {
        c.log_with_meta(
            &bytes,
            foxglove::PartialMetadata {
                log_time: Some(stamp_ns),
            },
        );
    }
}

fn log_raw(channel: &Option<Arc<RawChannel>>, bytes: &[u8], stamp_ns: u64) {
    if let Some(c) = channel {
        c.log_with_meta(
            bytes,
            foxglove::PartialMetadata {
                log_time: Some(stamp_ns),
            },
        );
    }
}

fn handle(
    input: Input,
    keys: &Keys,
    builder: &mut SceneBuilder,
    channels: &Channels,
    health: &mut Health,
    throttle: &mut Throttle,
    stats: &mut Stats,
) {
    let now = now_ns();
    match input {
        Input::Truth(truth) => {
            health.seen(&keys.sim_truth(), now);
            stats.truths += 1;
            if throttle.ready(now) {
                for out in builder.on_truth(&truth) {
                    if matches!(out.message, SceneMessage::Scene(_)) {
                        stats.scenes += 1;
                    }
                    channels.log(&out);
                }
            }
        }
        Input::Pose(pose, raw) => {
            health.seen(&keys.beacon_pose(), now);
            stats.poses += 1;
            log_raw(&channels.beacon, &raw, pose.stamp_ns);
            for out in builder.on_pose(&pose) {
                let is_scene = matches!(out.message, SceneMessage::Scene(_));
                // The measured scene shares the cap with the truth's.
                if is_scene && !throttle.ready(now) {
                    continue;
                }
                if is_scene {
                    stats.scenes += 1;
                }
                channels.log(&out);
            }
        }
        Input::Blobs(blobs) => {
            stats.blobs += 1;
            channels.log(&builder.on_blobs(&blobs));
        }
        Input::Image {
            cam,
            stamp_ns,
            jpeg,
        } => {
            stats.images += 1;
            stats.image_bytes += jpeg.len() as u64;
            if let Some(c) = channels.images.get(&cam) {
                let msg = CompressedImage {
                    timestamp: Some(scene::timestamp(stamp_ns)),
                    frame_id: cam.clone(),
                    data: jpeg.into(),
                    format: "jpeg".into(),
                };
                c.log_with_time(&msg, stamp_ns);
            }
        }
        Input::Valves(raw) => {
            health.seen(&keys.valves_state(), now);
            log_raw(&channels.valves, &raw, now);
        }
        Input::Progress(raw) => log_raw(&channels.progress, &raw, now),
        Input::Alive { key, up } => {
            if let Some((service, instance)) = keys.parse_alive(&key) {
                health.liveliness(&service, &instance, up);
            }
        }
    }
}

/// Everything the viewer keeps declared while it runs.
struct Subscriptions {
    _subs: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn queue(tx: &mpsc::Sender<Input>, input: Input, what: &str) {
    if tx.try_send(input).is_err() {
        tracing::debug!("viz queue full: {what} dropped");
    }
}

async fn subscribe(
    session: &zenoh::Session,
    keys: &Keys,
    cameras: &[String],
    tx: mpsc::Sender<Input>,
) -> Result<Subscriptions, VizError> {
    let z = |e: zenoh::Error| VizError::Zenoh(paul_common::one_line(&e.to_string()));
    let mut subs = Vec::new();

    let t = tx.clone();
    subs.push(
        session
            .declare_subscriber(keys.sim_truth())
            .callback(
                move |s| match serde_json::from_slice::<SimTruth>(&s.payload().to_bytes()) {
                    Ok(truth) => queue(&t, Input::Truth(truth), "truth"),
                    Err(e) => tracing::debug!("unreadable truth: {e}"),
                },
            )
            .await
            .map_err(z)?,
    );
    let t = tx.clone();
    subs.push(
        session
            .declare_subscriber(keys.beacon_pose())
            .callback(move |s| {
                let raw = s.payload().to_bytes().into_owned();
                match serde_json::from_slice::<BeaconPose>(&raw) {
                    Ok(pose) => queue(&t, Input::Pose(pose, raw), "pose"),
                    Err(e) => tracing::debug!("unreadable beacon pose: {e}"),
                }
            })
            .await
            .map_err(z)?,
    );
    for cam in cameras {
        let t = tx.clone();
        let name = cam.clone();
        subs.push(
            session
                .declare_subscriber(keys.camera_blobs(cam))
                .callback(move |s| {
                    match serde_json::from_slice::<CameraBlobs>(&s.payload().to_bytes()) {
                        Ok(mut b) => {
                            b.cam = name.clone();
                            queue(&t, Input::Blobs(b), "blobs");
                        }
                        Err(e) => tracing::debug!(camera = %name, "unreadable blobs: {e}"),
                    }
                })
                .await
                .map_err(z)?,
        );
        let t = tx.clone();
        let name = cam.clone();
        subs.push(
            session
                .declare_subscriber(keys.camera_image(cam))
                .callback(move |s| {
                    let stamp_ns = s
                        .attachment()
                        .and_then(|a| serde_json::from_slice::<CameraImageMeta>(&a.to_bytes()).ok())
                        .map_or_else(now_ns, |m| m.stamp_ns);
                    let input = Input::Image {
                        cam: name.clone(),
                        stamp_ns,
                        jpeg: s.payload().to_bytes().into_owned(),
                    };
                    queue(&t, input, "image");
                })
                .await
                .map_err(z)?,
        );
    }
    let t = tx.clone();
    subs.push(
        session
            .declare_subscriber(keys.valves_state())
            .callback(move |s| {
                let raw = s.payload().to_bytes().into_owned();
                if serde_json::from_slice::<ValveState>(&raw).is_ok() {
                    queue(&t, Input::Valves(raw), "valve state");
                }
            })
            .await
            .map_err(z)?,
    );
    let t = tx.clone();
    subs.push(
        session
            .declare_subscriber(keys.recorder_progress())
            .callback(move |s| {
                let raw = s.payload().to_bytes().into_owned();
                if serde_json::from_slice::<CampaignProgress>(&raw).is_ok() {
                    queue(&t, Input::Progress(raw), "progress");
                }
            })
            .await
            .map_err(z)?,
    );
    let t = tx;
    subs.push(
        session
            .liveliness()
            .declare_subscriber(keys.alive_all())
            .history(true)
            .callback(move |s| {
                let up = s.kind() == zenoh::sample::SampleKind::Put;
                queue(
                    &t,
                    Input::Alive {
                        key: s.key_expr().as_str().to_owned(),
                        up,
                    },
                    "liveliness change",
                );
            })
            .await
            .map_err(z)?,
    );
    Ok(Subscriptions { _subs: subs })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(text: &str) -> LoadedConfig {
        LoadedConfig {
            path: "rig.toml".into(),
            rig: paul_common::RigConfig::from_toml(text).unwrap(),
        }
    }

    #[test]
    fn settings_default_to_foxglove_on_loopback() {
        let s = Settings::from_config(&config("[rig]\nid = \"x\"\n"));
        assert_eq!((s.host.as_str(), s.port), ("127.0.0.1", 8765));
        assert_eq!(
            s.expected,
            ["valves", "camera", "triangulator", "recorder", "solver"]
        );
    }

    #[test]
    fn settings_follow_the_rig_file() {
        let s = Settings::from_config(&config(
            "[rig]\nid = \"x\"\n[viz]\nhost = \"0.0.0.0\"\nport = 9000\n[launch]\nservices = [\"sim\", \"viz\"]\n",
        ));
        assert_eq!((s.host.as_str(), s.port), ("0.0.0.0", 9000));
        assert_eq!(s.expected, ["sim"]);
    }

    #[test]
    fn the_layout_shows_the_topics_we_stream() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../deploy/foxglove/paul-rig.json"
        );
        let text = std::fs::read_to_string(path).unwrap();
        serde_json::from_str::<serde::de::IgnoredAny>(&text).unwrap();
        let keys = Keys::new("paul");
        let topics = paul_common::scene::SceneTopics::new(&keys);
        let mut wanted = vec![
            topics.scene.clone(),
            topics.pose.clone(),
            topics.transforms.clone(),
        ];
        for cam in ["cam0", "cam1"] {
            wanted.push(keys.camera_image(cam));
            wanted.push(topics.annotations(cam));
            wanted.push(topics.calibration(cam));
        }
        wanted.push(keys.beacon_pose());
        wanted.push(keys.recorder_progress());
        for c in 0..9 {
            wanted.push(format!("{}.channels[{c}].fill_ms", keys.valves_state()));
        }
        for t in wanted {
            assert!(text.contains(&format!("\"{t}")), "{t} is not in the layout");
        }
    }

    #[test]
    fn a_bad_viz_section_names_its_field() {
        let err = paul_common::RigConfig::from_toml("[rig]\nid = \"x\"\n[viz]\nscene_hz = 0\n")
            .unwrap_err();
        assert!(err.to_string().contains("viz.scene_hz"), "{err}");
    }
}
