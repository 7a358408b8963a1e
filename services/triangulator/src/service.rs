//! The `paul-triangulator` process: subscribes every camera's blobs, matches
//! them by stamp, solves each frame set and publishes `<ns>/beacon/pose`;
//! beside it answers the calibration keys ([`crate::calibration`]).
//! The calibration file is re-read when it changes (so `paulctl calibrate`
//! takes effect at once); while it is missing or bad every pose is invalid
//! and says why.

use std::future::Future;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};

use paul_common::msg::{BeaconPose, CameraBlobs, Spheres};
use paul_common::{now_ns, Keys, LoadedConfig};
use serde::Serialize;
use tokio::sync::mpsc;
use zenoh::bytes::Encoding;

use paul_common::calibration::{CalibError, Calibration};
use paul_vision::matcher::Matcher;
use paul_vision::pose::{BeaconGeometry, Gates, PoseSolver};

/// Red/blue distance from green when the rig file has no `[sim]` section
/// to take it from, mm.
pub const DEFAULT_SPHERE_OFFSET_MM: f64 = 25.0;
/// Frames queued between the subscribers and the solver; more are dropped.
const QUEUE: usize = 256;
/// How often the calibration file is checked for changes.
const RELOAD_PERIOD: Duration = Duration::from_secs(1);
/// How often the statistics are logged.
const STATS_PERIOD: Duration = Duration::from_secs(10);

/// Why the triangulator stopped.
#[derive(Debug, thiserror::Error)]
pub enum TriangulatorError {
    #[error("rig config {file}: {detail}")]
    Config { file: String, detail: String },
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// What the triangulator runs with, from the rig file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Settings {
    pub cameras: Vec<String>,
    /// Frames closer than this in stamp belong to one set, ns (half the
    /// fastest camera's frame period).
    pub tolerance_ns: u64,
    /// A set missing a camera is given up after this much newer data, ns.
    pub max_wait_ns: u64,
    pub calibration_file: Option<PathBuf>,
    pub sphere_offset_mm: f64,
    pub gate_px: f64,
}

impl Settings {
    pub fn from_config(cfg: &LoadedConfig) -> Settings {
        let cams = &cfg.rig.cameras;
        let fastest = cams.iter().map(|c| c.fps).fold(0.0, f64::max).max(1.0);
        let slowest = cams
            .iter()
            .map(|c| c.fps)
            .fold(f64::INFINITY, f64::min)
            .clamp(1.0, 1000.0);
        Settings {
            cameras: cams.iter().map(|c| c.name.clone()).collect(),
            tolerance_ns: (0.5e9 / fastest) as u64,
            max_wait_ns: ((4.0e9 / slowest) as u64).max(150_000_000),
            calibration_file: cfg.rig.calibration.file.as_ref().map(|p| cfg.resolve(p)),
            sphere_offset_mm: cfg
                .rig
                .sim
                .as_ref()
                .map_or(DEFAULT_SPHERE_OFFSET_MM, |s| s.beacon_sphere_offset_mm),
            gate_px: Gates::default().reprojection_px,
        }
    }
}

/// What `<ns>/triangulator/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> serde_json::Value {
    serde_json::to_value(Settings::from_config(cfg)).unwrap_or_default()
}

/// The solver, or why there is none.
struct Current {
    solver: Result<PoseSolver, String>,
    modified: Option<SystemTime>,
}

fn load_solver(s: &Settings) -> Current {
    let Some(file) = &s.calibration_file else {
        return Current {
            solver: Err("no calibration: the rig file has no `[calibration] file`".into()),
            modified: None,
        };
    };
    let modified = std::fs::metadata(file).and_then(|m| m.modified()).ok();
    let solver = Calibration::load(file)
        .and_then(|cal| {
            PoseSolver::new(
                &cal,
                file,
                &s.cameras,
                BeaconGeometry {
                    sphere_offset_mm: s.sphere_offset_mm,
                    ..BeaconGeometry::default()
                },
                Gates::default(),
            )
        })
        .map_err(|e: CalibError| e.to_string());
    match &solver {
        Ok(_) => tracing::info!(file = %file.display(), "calibration loaded"),
        Err(e) => tracing::error!("{e}"),
    }
    Current { solver, modified }
}

fn invalid(stamp_ns: u64, seq: u64, reason: String) -> BeaconPose {
    BeaconPose {
        stamp_ns,
        seq,
        valid: false,
        reason: Some(reason),
        position_mm: [0.0; 3],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        euler_zyx_deg: [0.0; 3],
        spheres_mm: Spheres::default(),
        reprojection_px: 0.0,
    }
}

/// Runs the triangulator until `shutdown` resolves.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    shutdown: impl Future<Output = ()>,
) -> Result<(), TriangulatorError> {
    let settings = Settings::from_config(&config);
    if settings.cameras.is_empty() {
        return Err(TriangulatorError::Config {
            file: config.path.display().to_string(),
            detail: "no [[cameras]]: the triangulator needs at least two".into(),
        });
    }
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let zerr = |e: zenoh::Error| TriangulatorError::Zenoh(e.to_string());
    let (tx, mut rx) = mpsc::channel::<CameraBlobs>(QUEUE);
    let mut subscribers = Vec::new();
    for cam in &settings.cameras {
        let tx = tx.clone();
        let name = cam.clone();
        let sub = session
            .declare_subscriber(keys.camera_blobs(cam))
            .callback(move |sample| {
                match serde_json::from_slice::<CameraBlobs>(&sample.payload().to_bytes()) {
                    Ok(mut b) => {
                        b.cam = name.clone();
                        if tx.try_send(b).is_err() {
                            tracing::warn!(camera = %name, "triangulator queue full: frame dropped");
                        }
                    }
                    Err(e) => tracing::warn!(camera = %name, "unreadable blobs: {e}"),
                }
            })
            .await
            .map_err(zerr)?;
        subscribers.push(sub);
    }
    drop(tx);
    let publisher = session
        .declare_publisher(keys.beacon_pose())
        .encoding(Encoding::APPLICATION_JSON)
        .await
        .map_err(zerr)?;

    let calibration = tokio::spawn(crate::calibration::serve(
        session.clone(),
        keys.clone(),
        settings.cameras.clone(),
    ));

    let mut matcher = Matcher::new(
        settings.cameras.clone(),
        settings.tolerance_ns,
        settings.max_wait_ns,
    );
    let mut current = load_solver(&settings);
    let mut stats = Stats::default();
    let mut seq = 0u64;
    let mut reload = tokio::time::interval(RELOAD_PERIOD);
    let mut report = tokio::time::interval(STATS_PERIOD);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            frame = rx.recv() => {
                let Some(frame) = frame else { break };
                for set in matcher.push(frame) {
                    let pose = match &current.solver {
                        Ok(solver) => solver.solve(&set, seq),
                        Err(why) => invalid(set.stamp_ns, seq, why.clone()),
                    };
                    seq += 1;
                    match serde_json::to_vec(&pose) {
                        Ok(body) => {
                            if let Err(e) = publisher.put(body).await {
                                tracing::warn!("cannot publish a pose: {e}");
                            }
                        }
                        Err(e) => tracing::warn!("cannot encode a pose: {e}"),
                    }
                    stats.add(&pose, now_ns());
                }
            }
            _ = reload.tick() => {
                let modified = settings
                    .calibration_file
                    .as_ref()
                    .and_then(|f| std::fs::metadata(f).and_then(|m| m.modified()).ok());
                if modified != current.modified {
                    current = load_solver(&settings);
                }
            }
            _ = report.tick() => stats.log(&matcher),
        }
    }
    calibration.abort();
    drop(subscribers);
    drop(publisher);
    Ok(())
}

/// Counters and frame-to-pose latencies since the last log line.
#[derive(Default)]
struct Stats {
    poses: u64,
    invalid: u64,
    latency_ms: Vec<f64>,
}

impl Stats {
    fn add(&mut self, pose: &BeaconPose, now: u64) {
        self.poses += 1;
        self.invalid += u64::from(!pose.valid);
        self.latency_ms
            .push(now.saturating_sub(pose.stamp_ns) as f64 / 1e6);
    }

    fn log(&mut self, matcher: &Matcher) {
        if self.poses == 0 {
            return;
        }
        self.latency_ms.sort_by(f64::total_cmp);
        let q = |p: f64| self.latency_ms[((self.latency_ms.len() - 1) as f64 * p) as usize];
        let m = matcher.stats();
        tracing::info!(
            poses = self.poses,
            invalid = self.invalid,
            latency_p50_ms = format!("{:.1}", q(0.5)),
            latency_p99_ms = format!("{:.1}", q(0.99)),
            late_frames = m.late,
            duplicate_frames = m.duplicate,
            "triangulator"
        );
        *self = Stats::default();
    }
}
