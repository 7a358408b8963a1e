//! The rig configuration (DESIGN §4): one TOML file per rig, read by every
//! service for the sections it needs, validated at start. An error names the
//! file, the field and what was expected.

mod sim;

pub use sim::SimParams;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

/// Why a rig config was refused.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read rig config {file}: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error("rig config {file}: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("rig config {file}: field `{field}`: {expected}")]
    Invalid {
        file: PathBuf,
        field: String,
        expected: String,
    },
}

/// A field-level validation failure, before the file name is attached.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {expected}")]
pub struct FieldError {
    pub field: String,
    pub expected: String,
}

impl FieldError {
    pub fn new(field: impl Into<String>, expected: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            expected: expected.into(),
        }
    }
}

/// Checks that `value` lies in `[lo, hi]` (and is finite).
pub fn check_range(field: &str, value: f64, lo: f64, hi: f64) -> Result<(), FieldError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("expected a number from {lo} to {hi}, got {value}"),
        ))
    }
}

/// The whole rig file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigConfig {
    pub rig: RigSection,
    #[serde(default)]
    pub arm: ArmSection,
    #[serde(default)]
    pub safety: SafetySection,
    #[serde(default)]
    pub zenoh: ZenohSection,
    #[serde(default)]
    pub valves: ValvesSection,
    #[serde(default)]
    pub cameras: Vec<CameraSection>,
    /// The beacon's LEDs.
    #[serde(default)]
    pub beacon: BeaconSection,
    #[serde(default)]
    pub calibration: CalibrationSection,
    #[serde(default)]
    pub recorder: RecorderSection,
    #[serde(default)]
    pub solver: SolverSection,
    /// The live viewer's Foxglove WebSocket server.
    #[serde(default)]
    pub viz: VizSection,
    /// The simulated rig's physics; only in a simulated rig's file.
    #[serde(default)]
    pub sim: Option<SimParams>,
    /// Which services `paulctl up` starts, in order.
    #[serde(default)]
    pub launch: LaunchSection,
}

/// `[rig]`: identity and air supply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    /// Rig id, written into every dataset sample.
    pub id: String,
    /// Key-expression namespace (`<ns>` of DESIGN §3).
    #[serde(default = "default_namespace")]
    pub namespace: String,
    /// Longest inflation time of a dataset, ms (the paper's t_max).
    #[serde(default = "default_t_max_ms")]
    pub t_max_ms: f64,
    /// Supply line pressure, bar.
    #[serde(default = "default_pressure")]
    pub line_pressure_bar: f64,
    /// Rig seconds per wall-clock second: 1 for a real rig; a simulated rig
    /// may run up to 50 times faster. Every service reads it (the gateway
    /// beats faster, the recorder converts stamps), so it lives here, not in
    /// `[sim]`.
    #[serde(default = "default_time_scale")]
    pub time_scale: f64,
}

fn default_namespace() -> String {
    "paul".into()
}
fn default_t_max_ms() -> f64 {
    1000.0
}
fn default_pressure() -> f64 {
    1.2
}
fn default_time_scale() -> f64 {
    1.0
}

/// `[arm]`: segments and the channel map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmSection {
    pub segments: usize,
    pub bladders_per_segment: usize,
}

impl Default for ArmSection {
    fn default() -> Self {
        Self {
            segments: paul_protocol::paul::SEGMENTS,
            bladders_per_segment: paul_protocol::paul::BLADDERS_PER_SEGMENT,
        }
    }
}

impl ArmSection {
    /// Number of valve channels (`c = bladders_per_segment * segment + bladder`).
    pub fn channels(&self) -> usize {
        self.segments * self.bladders_per_segment
    }
    /// The segment a channel belongs to.
    pub fn segment_of(&self, channel: usize) -> usize {
        channel / self.bladders_per_segment
    }
}

/// `[safety]`: the limits both the firmware and the gateway enforce.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SafetySection {
    /// Most air a bladder may hold, ms-equivalents (≤ 1500, the burst limit).
    pub budget_ms: f64,
    /// At most this many bladders of one segment inflated at once.
    pub max_inflated_per_segment: usize,
    /// Exhaust takes this many times the inflation time (1.45 at 1.2 bar).
    pub deflation_factor: f64,
    /// Transitions between two non-zero states are scaled by this (1.2).
    pub transition_factor: f64,
    /// The bench vents everything when no heartbeat arrives for this long.
    pub heartbeat_timeout_ms: u32,
    /// The bladders of a `set` may fill together, as the paper's bench
    /// opened its valves together (the supply is shared, so each gets less
    /// air than alone); off, one inflation at a time. Either way the fill
    /// estimates count every open inflation millisecond as full flow, and
    /// a segment holds at most `max_inflated_per_segment` inflated bladders.
    #[serde(default)]
    pub fill_together: bool,
}

impl SafetySection {
    /// The limits the bench enforces by itself, from this section: the one
    /// place they are built (the gateway sends them, the simulated bench
    /// boots with them). The budget rounds down, so the bench is never
    /// looser than the file. [`RigConfig::validate`] has checked each field
    /// against the protocol's ranges, so the result always validates.
    pub fn bench_limits(&self) -> paul_protocol::Limits {
        let mut limits = paul_protocol::Limits::uniform(self.budget_ms.floor() as u16);
        limits.heartbeat_timeout_ms = self.heartbeat_timeout_ms as u16;
        limits.deflation_milli = (self.deflation_factor * 1000.0).round() as u16;
        limits.fill_together = self.fill_together;
        limits
    }
}

impl Default for SafetySection {
    fn default() -> Self {
        Self {
            budget_ms: 1000.0,
            max_inflated_per_segment: 2,
            deflation_factor: paul_protocol::paul::DEFLATION_FACTOR,
            transition_factor: 1.2,
            heartbeat_timeout_ms: u32::from(paul_protocol::DEFAULT_HEARTBEAT_TIMEOUT_MS),
            fill_together: false,
        }
    }
}

/// How a process joins zenoh (`[zenoh] mode`, `-m/--mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    /// Talks to the other peers directly (the default on one machine).
    Peer,
    /// Talks through a router (`zenohd`), for a rig on several machines.
    Client,
    /// Is a router itself.
    Router,
}

/// `[zenoh]`: how each process joins the rig's zenoh network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSection {
    /// `peer`, `client` or `router`.
    pub mode: ZenohMode,
    /// Endpoint each service listens on, by service name (`sim`, `valves`, …);
    /// a service without one listens nowhere (it only connects), as every
    /// client of a router does.
    #[serde(default)]
    pub listen: BTreeMap<String, String>,
    /// Extra endpoints every process connects to (a router, a remote machine).
    #[serde(default)]
    pub connect: Vec<String>,
    /// Multicast scouting; off by default (slow and flaky in containers).
    #[serde(default)]
    pub multicast_scouting: bool,
    /// A full zenoh config file (JSON5) to start from, relative to the rig file.
    pub config_file: Option<PathBuf>,
}

impl Default for ZenohSection {
    fn default() -> Self {
        Self {
            mode: ZenohMode::Peer,
            listen: BTreeMap::new(),
            connect: Vec::new(),
            multicast_scouting: false,
            config_file: None,
        }
    }
}

/// `[valves]`: the serial link to the bench.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValvesSection {
    /// Serial device (a stable name: udev symlink, `/dev/serial/by-id/…`, or the
    /// simulated bench's pty symlink).
    pub port: PathBuf,
    /// Baud rate; 1200 is refused as it is parsed (it erases a Due).
    pub baud: paul_protocol::Baud,
    /// Period of the gateway's heartbeat to the bench, ms.
    pub heartbeat_ms: u32,
    /// Period of `<ns>/valves/state`, ms.
    pub state_period_ms: u32,
}

/// Default period of the gateway's heartbeat, ms: six to the bench's default
/// timeout ([`paul_protocol::DEFAULT_HEARTBEAT_TIMEOUT_MS`]), so a few late
/// ones never trip it.
pub const DEFAULT_HEARTBEAT_MS: u32 = 25;

impl Default for ValvesSection {
    fn default() -> Self {
        Self {
            port: PathBuf::from("/dev/paul-bench"),
            baud: paul_protocol::Baud::DEFAULT,
            heartbeat_ms: DEFAULT_HEARTBEAT_MS,
            state_period_ms: 100,
        }
    }
}

/// Where a camera's frames come from (`source` of `[[cameras]]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CameraSource {
    /// A V4L2 device through OpenCV's `VideoCapture` (`device`).
    V4l2,
    /// A video file or a folder of images (`device`), to re-run footage.
    File,
    /// Rendered from `<ns>/sim/truth` by the virtual camera.
    Sim,
}

impl CameraSource {
    /// The rig-file spelling.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::V4l2 => "v4l2",
            Self::File => "file",
            Self::Sim => "sim",
        }
    }
}

/// One `[[cameras]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSection {
    /// Camera name, used in keys (`<ns>/camera/<name>/…`).
    pub name: String,
    /// Where frames come from.
    pub source: CameraSource,
    /// `/dev/video0` for v4l2, a video or folder for file; unused for sim.
    #[serde(default)]
    pub device: Option<PathBuf>,
    #[serde(default = "default_width")]
    pub width: u32,
    #[serde(default = "default_height")]
    pub height: u32,
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Rate of the JPEG frames on `<ns>/camera/<name>/image`, frames per
    /// second (0: none); the blobs go out for every frame regardless.
    #[serde(default = "default_image_fps")]
    pub image_fps: f64,
}

fn default_width() -> u32 {
    1920
}
fn default_height() -> u32 {
    1080
}
fn default_fps() -> f64 {
    30.0
}
fn default_image_fps() -> f64 {
    2.0
}

/// `[calibration]`: where camera intrinsics and extrinsics live.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct CalibrationSection {
    /// OpenCV YAML calibration file, relative to the rig file.
    pub file: Option<PathBuf>,
}

/// `[recorder]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderSection {
    /// Folder for MCAP recordings, relative to the rig file.
    pub dir: PathBuf,
}

impl Default for RecorderSection {
    fn default() -> Self {
        Self {
            dir: PathBuf::from("recordings"),
        }
    }
}

/// `[solver]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    /// Dataset MCAP files loaded at start, relative to the rig file.
    pub datasets: Vec<PathBuf>,
}

/// `[beacon]`: the beacon's LED spheres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeaconSection {
    /// Brightness of the red, green and blue spheres (0-255) the valve
    /// gateway lights them at whenever the bench link comes up (default
    /// full: 255, 255, 255). Moves and camera campaigns light them fully.
    #[serde(default = "default_led_rgb")]
    pub led_rgb: [u8; 3],
}

fn default_led_rgb() -> [u8; 3] {
    [255; 3]
}

impl Default for BeaconSection {
    fn default() -> Self {
        Self {
            led_rgb: default_led_rgb(),
        }
    }
}

/// `[viz]`: where `paul-viz` serves Foxglove's WebSocket protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VizSection {
    /// Address to bind (default loopback: Foxglove on the same machine).
    #[serde(default = "default_viz_host")]
    pub host: String,
    /// TCP port (default 8765, Foxglove's; 0 picks a free one).
    #[serde(default = "default_viz_port")]
    pub port: u16,
    /// Highest scene rate sent to clients, Hz (the truth and poses may come faster).
    #[serde(default = "default_viz_scene_hz")]
    pub scene_hz: f64,
}

fn default_viz_host() -> String {
    "127.0.0.1".into()
}
fn default_viz_port() -> u16 {
    8765
}
fn default_viz_scene_hz() -> f64 {
    30.0
}

impl Default for VizSection {
    fn default() -> Self {
        Self {
            host: default_viz_host(),
            port: default_viz_port(),
            scene_hz: default_viz_scene_hz(),
        }
    }
}

/// `[launch]`: what `paulctl up` starts. The names are paulctl's to check:
/// this crate knows no service by name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct LaunchSection {
    /// Service names, started in this order (default: every service).
    pub services: Option<Vec<String>>,
}

/// A rig config and the file it came from (relative paths resolve against it).
#[derive(Debug, Clone)]
pub struct LoadedConfig {
    pub path: PathBuf,
    pub rig: RigConfig,
}

impl LoadedConfig {
    /// Resolves a path from the config against the config file's folder.
    pub fn resolve(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path
                .parent()
                .map(|d| d.join(p))
                .unwrap_or_else(|| p.to_path_buf())
        }
    }
}

impl RigConfig {
    /// Reads, parses and validates a rig file.
    pub fn load(path: &Path) -> Result<LoadedConfig, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        let rig = Self::from_toml(&text).map_err(|e| e.with_file(path))?;
        Ok(LoadedConfig {
            path: path.to_path_buf(),
            rig,
        })
    }

    /// Parses and validates TOML text.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let rig: RigConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            file: PathBuf::new(),
            message: crate::one_line(&e.to_string()),
        })?;
        rig.validate().map_err(|e| ConfigError::Invalid {
            file: PathBuf::new(),
            field: e.field,
            expected: e.expected,
        })?;
        Ok(rig)
    }

    /// Checks every value against its documented range.
    pub fn validate(&self) -> Result<(), FieldError> {
        let r = &self.rig;
        if r.id.trim().is_empty() {
            return Err(FieldError::new("rig.id", "expected a non-empty rig id"));
        }
        if r.namespace.is_empty()
            || r.namespace
                .chars()
                .any(|c| matches!(c, '*' | '$' | '?' | '#' | '@' | ' '))
            || r.namespace.starts_with('/')
            || r.namespace.ends_with('/')
        {
            return Err(FieldError::new(
                "rig.namespace",
                format!(
                    "expected a plain key prefix such as \"paul\", got {:?}",
                    r.namespace
                ),
            ));
        }
        check_range("rig.t_max_ms", r.t_max_ms, 1.0, 1500.0)?;
        check_range("rig.line_pressure_bar", r.line_pressure_bar, 0.1, 3.0)?;
        check_range("rig.time_scale", r.time_scale, 1.0, 50.0)?;
        if self.viz.host.trim().is_empty() {
            return Err(FieldError::new(
                "viz.host",
                "expected an address to bind, such as \"127.0.0.1\"",
            ));
        }
        check_range("viz.scene_hz", self.viz.scene_hz, 1.0, 200.0)?;

        let a = &self.arm;
        if !(1..=4).contains(&a.segments) {
            return Err(FieldError::new(
                "arm.segments",
                format!("expected 1 to 4 segments, got {}", a.segments),
            ));
        }
        if !(1..=4).contains(&a.bladders_per_segment) {
            return Err(FieldError::new(
                "arm.bladders_per_segment",
                format!("expected 1 to 4, got {}", a.bladders_per_segment),
            ));
        }
        if a.channels() > paul_protocol::MAX_CHANNELS {
            return Err(FieldError::new(
                "arm",
                format!(
                    "expected at most {} channels (what a bench drives), got {}",
                    paul_protocol::MAX_CHANNELS,
                    a.channels()
                ),
            ));
        }

        let s = &self.safety;
        check_range(
            "safety.budget_ms",
            s.budget_ms,
            1.0,
            f64::from(paul_protocol::HARD_BUDGET_CAP_MS),
        )?;
        if s.max_inflated_per_segment == 0 || s.max_inflated_per_segment > a.bladders_per_segment {
            return Err(FieldError::new(
                "safety.max_inflated_per_segment",
                format!(
                    "expected 1 to {} (bladders per segment), got {}",
                    a.bladders_per_segment, s.max_inflated_per_segment
                ),
            ));
        }
        check_range("safety.deflation_factor", s.deflation_factor, 1.0, 3.0)?;
        check_range("safety.transition_factor", s.transition_factor, 1.0, 2.0)?;
        check_range(
            "safety.heartbeat_timeout_ms",
            s.heartbeat_timeout_ms as f64,
            f64::from(paul_protocol::MIN_HEARTBEAT_TIMEOUT_MS),
            f64::from(paul_protocol::MAX_HEARTBEAT_TIMEOUT_MS),
        )?;
        let z = &self.zenoh;
        for (name, ep) in &z.listen {
            check_endpoint(&format!("zenoh.listen.{name}"), ep)?;
        }
        for (i, ep) in z.connect.iter().enumerate() {
            check_endpoint(&format!("zenoh.connect[{i}]"), ep)?;
        }

        let v = &self.valves;
        if !matches!(
            v.baud.get(),
            9600 | 19200 | 38400 | 57600 | 115_200 | 230_400 | 460_800
        ) {
            return Err(FieldError::new(
                "valves.baud",
                format!(
                    "expected a standard rate such as 115200, got {}",
                    v.baud.get()
                ),
            ));
        }
        check_range("valves.heartbeat_ms", v.heartbeat_ms as f64, 5.0, 1000.0)?;
        if v.heartbeat_ms * 2 > s.heartbeat_timeout_ms {
            return Err(FieldError::new(
                "valves.heartbeat_ms",
                format!(
                    "expected at most half of safety.heartbeat_timeout_ms ({} ms), got {}",
                    s.heartbeat_timeout_ms, v.heartbeat_ms
                ),
            ));
        }
        check_range(
            "valves.state_period_ms",
            v.state_period_ms as f64,
            5.0,
            10_000.0,
        )?;

        let mut names = std::collections::BTreeSet::new();
        for (i, c) in self.cameras.iter().enumerate() {
            let f = |k: &str| format!("cameras[{i}].{k}");
            if c.name.is_empty()
                || !c
                    .name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '_' || ch == '-')
            {
                return Err(FieldError::new(
                    f("name"),
                    format!("expected letters, digits, '-' or '_', got {:?}", c.name),
                ));
            }
            if !names.insert(c.name.clone()) {
                return Err(FieldError::new(
                    f("name"),
                    format!("camera {:?} is listed twice", c.name),
                ));
            }
            if c.source != CameraSource::Sim && c.device.is_none() {
                return Err(FieldError::new(
                    f("device"),
                    format!("a {} camera needs a device", c.source.as_str()),
                ));
            }
            check_range(&f("width"), c.width as f64, 64.0, 8192.0)?;
            check_range(&f("height"), c.height as f64, 48.0, 8192.0)?;
            check_range(&f("fps"), c.fps, 0.1, 240.0)?;
            check_range(&f("image_fps"), c.image_fps, 0.0, 60.0)?;
        }

        if let Some(sim) = &self.sim {
            sim.validate(self)?;
        }
        Ok(())
    }
}

fn check_endpoint(field: &str, ep: &str) -> Result<(), FieldError> {
    let ok = ep
        .split_once('/')
        .map(|(proto, addr)| {
            matches!(
                proto,
                "tcp" | "udp" | "tls" | "quic" | "ws" | "unixsock-stream"
            ) && !addr.is_empty()
        })
        .unwrap_or(false);
    if ok {
        Ok(())
    } else {
        Err(FieldError::new(
            field,
            format!("expected a zenoh endpoint such as \"tcp/127.0.0.1:7447\", got {ep:?}"),
        ))
    }
}

impl ConfigError {
    fn with_file(self, path: &Path) -> Self {
        let file = path.to_path_buf();
        match self {
            ConfigError::Parse { message, .. } => ConfigError::Parse { file, message },
            ConfigError::Invalid {
                field, expected, ..
            } => ConfigError::Invalid {
                file,
                field,
                expected,
            },
            other => other,
        }
    }
}

#[cfg(test)]
mod tests;
