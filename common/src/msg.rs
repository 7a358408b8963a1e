//! The public JSON shapes of DESIGN §11, once, for every process.
//!
//! Field names and units are the project's public interface (lengths in mm,
//! angles in degrees, times in ms unless a name says `_pct` or `_ns`). Each type
//! has a round-trip test against literal JSON text below, so renaming a field
//! fails a test. Extra fields may be added; none may change meaning.

use serde::{Deserialize, Serialize};

mod moves;
mod recorder;
mod solver;
mod vision;
mod viz;
pub use moves::*;
pub use recorder::*;
pub use solver::*;
pub use vision::*;
pub use viz::*;

/// A point or vector in the rig frame, mm.
pub type Vec3 = [f64; 3];
/// A unit quaternion `[w, x, y, z]`.
pub type QuatWxyz = [f64; 4];
/// Intrinsic Z-Y-X Euler angles `[yaw z, pitch y, roll x]`, degrees.
pub type EulerZyxDeg = [f64; 3];

/// One of the beacon's spheres; JSON `green`, `red`, `blue` (the tip is green).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sphere {
    Green,
    Red,
    Blue,
}

impl Sphere {
    /// All three, in the order of DESIGN §11.
    pub const ALL: [Sphere; 3] = [Sphere::Green, Sphere::Red, Sphere::Blue];

    /// `green`, `red` or `blue`, as in the public JSON shapes.
    pub fn key(self) -> &'static str {
        match self {
            Sphere::Green => "green",
            Sphere::Red => "red",
            Sphere::Blue => "blue",
        }
    }

    /// The sphere of a key (`green`, `red`, `blue`).
    pub fn from_key(key: &str) -> Option<Sphere> {
        Sphere::ALL.into_iter().find(|c| c.key() == key)
    }

    /// Its LED's brightness in an `[r, g, b]` LED command.
    pub fn brightness(self, led_rgb: [u8; 3]) -> u8 {
        match self {
            Sphere::Red => led_rgb[0],
            Sphere::Green => led_rgb[1],
            Sphere::Blue => led_rgb[2],
        }
    }

    /// The sphere's centre in `spheres`.
    pub fn centre(self, spheres: &Spheres) -> Vec3 {
        match self {
            Sphere::Green => spheres.green,
            Sphere::Red => spheres.red,
            Sphere::Blue => spheres.blue,
        }
    }
}

impl std::fmt::Display for Sphere {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.key())
    }
}

impl std::str::FromStr for Sphere {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Sphere::from_key(s).ok_or_else(|| format!("expected green, red or blue, got {s:?}"))
    }
}

/// The three beacon sphere centres, mm. The tip position is the green one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Spheres {
    /// Green sphere centre, mm.
    pub green: Vec3,
    /// Red sphere centre, mm.
    pub red: Vec3,
    /// Blue sphere centre, mm.
    pub blue: Vec3,
}

/// A pose: tip position and orientation in both conventions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position_mm: Vec3,
    pub quaternion_wxyz: QuatWxyz,
    pub euler_zyx_deg: EulerZyxDeg,
}

/// `<ns>/beacon/pose`: the triangulated beacon.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BeaconPose {
    pub stamp_ns: u64,
    pub seq: u64,
    pub valid: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    pub position_mm: Vec3,
    pub quaternion_wxyz: QuatWxyz,
    pub euler_zyx_deg: EulerZyxDeg,
    pub spheres_mm: Spheres,
    pub reprojection_px: f64,
}

/// One detected sphere in one camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Blob {
    /// `green`, `red` or `blue`.
    pub color: String,
    pub u: f64,
    pub v: f64,
    pub radius_px: f64,
    pub score: f64,
}

/// What one camera frame showed of one sphere's colour, placed or not: the
/// centroid and the area of its lit pixels as they appear, the part that
/// nearer spheres and the arm leave in view. The triangulator's model fit
/// explains these with the beacon's projected discs, drawn nearest first,
/// so a sphere mostly behind another still counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlobPart {
    /// `green`, `red` or `blue`.
    pub color: String,
    /// Centroid of the part in view, pixels.
    pub u: f64,
    pub v: f64,
    /// Its area, pixels.
    pub area_px: f64,
}

/// `<ns>/camera/<cam>/blobs`: the detections of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraBlobs {
    pub cam: String,
    pub seq: u64,
    pub stamp_ns: u64,
    /// The spheres placed (centre of each disc).
    pub blobs: Vec<Blob>,
    /// What each colour showed (see [`BlobPart`]); empty from cameras that
    /// do not say.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<BlobPart>,
}

/// Where a dataset's poses came from. A generated dataset (straight from the
/// simulated physics, no cameras) must never pass for a measured one.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum SampleSource {
    /// Measured by the cameras and the triangulator (real or simulated rig).
    #[default]
    Camera,
    /// Computed directly from the simulator's physics.
    Generated,
    /// Measured on the simulated rig by a campaign, the pose taken from the
    /// simulator's ground truth (`<ns>/sim/truth`) instead of the cameras.
    Truth,
}

impl std::fmt::Display for SampleSource {
    /// The name the JSON uses (`camera`, `generated`, `truth`).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            SampleSource::Camera => "camera",
            SampleSource::Generated => "generated",
            SampleSource::Truth => "truth",
        })
    }
}

/// Conditions a dataset sample was taken under.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct SampleMeta {
    /// Line pressure, bar.
    pub pressure_bar: f64,
    /// Temperature, °C.
    pub temperature_c: f64,
    /// Payload at the tip, g.
    pub payload_g: f64,
}

/// `<ns>/dataset/sample` and the MCAP dataset channel: one inflation-time
/// vector and the pose it produced.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct DatasetSample {
    /// Rig id.
    pub rig: String,
    /// Dataset id.
    pub dataset: String,
    /// Sample index in the dataset.
    pub index: u64,
    /// ns since the Unix epoch, wall clock, of the settled pose.
    pub stamp_ns: u64,
    /// Longest inflation time, ms.
    pub t_max_ms: f64,
    /// Inflation times, percent of `t_max_ms`, one per channel.
    pub times_pct: Vec<f64>,
    /// Tip (green sphere) position in the rig frame, mm.
    pub position_mm: Vec3,
    /// Tip orientation, unit quaternion [w, x, y, z].
    pub quaternion_wxyz: QuatWxyz,
    /// Tip orientation, intrinsic Z-Y-X Euler angles [yaw, pitch, roll], degrees.
    pub euler_zyx_deg: EulerZyxDeg,
    /// Beacon sphere centres in the rig frame, mm.
    pub spheres_mm: Spheres,
    /// Mean reprojection error, px.
    pub reprojection_px: f64,
    /// Time waited for the arm to settle, ms.
    pub settle_ms: f64,
    /// Conditions the sample was taken under.
    pub meta: SampleMeta,
    /// Camera-measured or generated; absent means camera-measured.
    #[serde(default)]
    pub source: SampleSource,
}

/// Which model a kinematics query should use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The paper's: inverse-distance weighted mean of the 3 nearest samples.
    Paper,
    /// The project's best model.
    Default,
}

/// `<ns>/solver/fk` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FkRequest {
    pub times_ms: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// Also answer the model's Jacobian at `times_ms` ([`FkReply::jacobian`]);
    /// only the `default` model has one (the paper's look-up has no derivative).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub jacobian: bool,
}

/// `<ns>/solver/fk` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FkReply {
    pub position_mm: Vec3,
    pub quaternion_wxyz: QuatWxyz,
    pub euler_zyx_deg: EulerZyxDeg,
    pub method: Method,
    /// Dataset indices of the samples the answer was built from.
    pub neighbours: Vec<u64>,
    /// The model's derivatives by each time, when the request asked for them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jacobian: Option<FkJacobian>,
}

/// The forward model's local Jacobian ([`FkReply::jacobian`]): one entry per
/// channel, in channel order (one per time of the request), each the
/// derivative by that channel's time in ms, the other times held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FkJacobian {
    /// `d position_mm / d times_ms[c]`: the tip's velocity `[x, y, z]` in
    /// the rig frame, mm per ms.
    pub position_mm_per_ms: Vec<Vec3>,
    /// The tip's rate of rotation by `times_ms[c]`, as a rotation vector in
    /// the rig frame (axis times angle, `[x, y, z]`), degrees per ms: the
    /// limit of `(q(t + h) · q(t)⁻¹).scaled_axis() / h` in degrees, the
    /// rotation applied on the left of the current orientation.
    pub rotation_deg_per_ms: Vec<Vec3>,
}

/// `<ns>/solver/ik` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IkRequest {
    pub position_mm: Vec3,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_wxyz: Option<QuatWxyz>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_zyx_deg: Option<EulerZyxDeg>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub current_times_ms: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// With an orientation target: how many mm one degree of orientation
    /// error counts as (the solver's default is 1 mm per degree).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mm_per_deg: Option<f64>,
}

/// `<ns>/solver/ik` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IkReply {
    pub times_ms: Vec<f64>,
    pub predicted: Pose,
    pub predicted_error_mm: f64,
    pub reachable: bool,
    pub method: Method,
}

/// `<ns>/solver/info` reply: the table, and what every service's info says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverInfo {
    pub samples: u64,
    pub datasets: Vec<String>,
    pub t_max_ms: f64,
    pub methods: Vec<Method>,
    /// The `default` model in use; absent until its first fit is done.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelInfo>,
    /// Service, instance, version, namespace, rig and config summary.
    #[serde(flatten, default, skip_serializing_if = "Option::is_none")]
    pub service: Option<ServiceInfo>,
}

/// What the solver's `default` model was fitted on and learnt ([`SolverInfo::model`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelInfo {
    /// Table rows the model was fitted on (the table may have grown since:
    /// the model is refitted once enough samples have joined).
    pub samples: u64,
    /// Rows whose kernels a prediction sums: `samples`, or fewer for a large
    /// table projected on a basis of its rows.
    pub basis: u64,
    /// The valves' rise time the model learnt from the data, ms.
    pub rise_ms: f64,
    /// The scatter of measured positions about the model, as its noise term
    /// learnt it: the rig's repeatability and the cameras' noise, plus what
    /// the model cannot follow; a standard deviation per axis (the mean of
    /// x, y and z), mm.
    pub noise_mm: f64,
    /// How long the fit took, s.
    pub fit_s: f64,
}

/// `<ns>/valves/command`: one actuation request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum ValveCommand {
    /// Inflate one channel for `ms` milliseconds.
    Inflate { channel: usize, ms: f64 },
    /// Exhaust one channel for `ms` milliseconds (before the deflation factor).
    Exhaust { channel: usize, ms: f64 },
    /// Go from the current state to these inflation times under the rig policy.
    Set { times_ms: Vec<f64> },
    /// Vent every channel at once.
    VentAll,
    /// Clear a latched fault.
    Rearm,
    /// Beacon LED brightness, 0–255 each.
    Led { rgb: [u8; 3] },
    /// Take the hold on the valves, or renew it (the request's
    /// [`ValveRequest::holder`] names the holder): while it lasts, the
    /// gateway refuses actuation from anyone else with `busy`.
    Hold {
        /// What the holder does, for the refusal others get.
        #[serde(default, skip_serializing_if = "String::is_empty")]
        what: String,
        /// How long the hold lasts unless renewed, ms (default
        /// [`HOLD_LEASE_MS`], from 500 to 30 000).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        lease_ms: Option<f64>,
    },
    /// Give the hold back (only its holder may; a free hold is no error).
    Release,
}

/// A hold's lease unless the request says otherwise, ms.
pub const HOLD_LEASE_MS: f64 = 3000.0;
/// The range a hold's `lease_ms` may take, ms.
pub const HOLD_LEASE_RANGE_MS: std::ops::RangeInclusive<f64> = 500.0..=30_000.0;

/// `<ns>/valves/command` as sent: a [`ValveCommand`] and, from the tool that
/// holds the valves (or takes or releases the hold), its name. Without
/// `holder` the JSON is the command's own, e.g.
/// `{"op":"set","times_ms":[..],"holder":"campaign c-3"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValveRequest {
    #[serde(flatten)]
    pub command: ValveCommand,
    /// Who sends it: the name the hold was taken under.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub holder: Option<String>,
}

impl ValveRequest {
    /// `command` from `holder`, if any.
    pub fn new(command: ValveCommand, holder: Option<&str>) -> Self {
        Self {
            command,
            holder: holder.map(str::to_string),
        }
    }
}

impl From<ValveCommand> for ValveRequest {
    fn from(command: ValveCommand) -> Self {
        Self {
            command,
            holder: None,
        }
    }
}

/// Who holds the valves, in [`ValveState::hold`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ValveHold {
    /// The holder's name, e.g. `campaign c-3`.
    pub holder: String,
    /// What it does, e.g. `uniform campaign, 1200 samples`.
    #[serde(default)]
    pub what: String,
    /// When the hold was taken (wall clock, ns since the Unix epoch).
    pub since_ns: u64,
    /// How long until it lapses unless renewed, ms.
    pub expires_in_ms: f64,
}

/// `<ns>/valves/command` success reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ValveReply {
    pub ok: bool,
    pub state: ValveState,
    /// The timed valve commands the request became, in the order they ran.
    #[serde(default)]
    pub steps: Vec<ValveStep>,
}

/// One timed valve command the gateway sent for a request.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ValveStep {
    pub channel: u8,
    /// `inflate` or `exhaust`.
    pub mode: ChannelMode,
    /// Valve time sent, ms (factors applied).
    pub ms: u16,
    /// Valve time the bench ran, ms.
    pub actual_ms: u16,
    /// The bench's completion was lost on the line and inferred from a state.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub inferred: bool,
}

/// What one valve channel is doing (`inflate`, `hold`, `exhaust`): the
/// bench protocol's own type, so the wire and the JSON share one definition.
pub use paul_protocol::ChannelMode;

/// Fill below which a bladder counts as empty, ms-equivalents (and a time
/// below which a bladder counts as not inflated).
pub const EMPTY_MS: f64 = 0.5;

/// One channel in the valve state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ChannelState {
    pub mode: ChannelMode,
    /// Estimated fill, ms-equivalents of inflation.
    pub fill_ms: f64,
    /// How much more may be inflated before the budget, ms-equivalents.
    pub budget_left_ms: f64,
}

impl ChannelState {
    /// Whether the estimate says the bladder holds no air ([`EMPTY_MS`]).
    pub fn is_empty(&self) -> bool {
        self.fill_ms < EMPTY_MS
    }
}

/// `<ns>/valves/state`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct ValveState {
    pub stamp_ns: u64,
    pub connected: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub latched_fault: Option<String>,
    pub channels: Vec<ChannelState>,
    /// Inflation times the arm is at, per channel, ms (what `set` moves from).
    #[serde(default)]
    pub times_ms: Vec<f64>,
    /// The serial port the gateway drives.
    #[serde(default)]
    pub port: String,
    /// Why the link is not ready, when it is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub problem: Option<String>,
    /// Recent bench faults, newest last.
    #[serde(default)]
    pub faults: Vec<String>,
    /// The bench's own counters (absent while no state has arrived).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bench: Option<BenchCounters>,
    /// The gateway's link counters.
    #[serde(default)]
    pub link: LinkCounters,
    /// Who holds the valves, when someone does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hold: Option<ValveHold>,
}

impl ValveState {
    /// Connected, and every bladder empty by the estimate.
    pub fn all_empty(&self) -> bool {
        self.connected && self.channels.iter().all(ChannelState::is_empty)
    }

    /// Whether `other` differs in what a client waits for: the link, a
    /// latched fault, a channel's mode or whether it is empty (not the fill
    /// as it runs, nor the counters).
    pub fn phase_differs(&self, other: &ValveState) -> bool {
        self.connected != other.connected
            || self.latched_fault != other.latched_fault
            || self.channels.len() != other.channels.len()
            || self
                .channels
                .iter()
                .zip(&other.channels)
                .any(|(a, b)| a.mode != b.mode || a.is_empty() != b.is_empty())
    }
}

/// What the bench reports of itself, in [`ValveState`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
pub struct BenchCounters {
    pub uptime_ms: u32,
    /// Timed commands waiting on the bench.
    pub queued: u8,
    /// The e-stop input is asserted.
    pub estop_input: bool,
    pub rx_corrupt: u32,
    pub rx_dropped: u32,
    pub tx_dropped: u32,
}

/// The gateway's side of the serial link, in [`ValveState`].
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
pub struct LinkCounters {
    /// Frames resent.
    pub resends: u64,
    /// Corrupt frames received.
    pub rx_corrupt: u64,
    /// Completions inferred from a state (the bench's report was lost).
    pub inferred_completions: u64,
    /// Handshakes completed.
    pub handshakes: u64,
    /// Times the port was re-opened after losing it.
    pub reconnects: u64,
}

/// `<ns>/sim/truth`: ground truth of the simulated rig.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimTruth {
    pub stamp_ns: u64,
    pub sim_time_s: f64,
    pub fills_ms: Vec<f64>,
    pub position_mm: Vec3,
    pub quaternion_wxyz: QuatWxyz,
    pub spheres_mm: Spheres,
    pub payload_g: f64,
    pub punctured: Vec<usize>,
    /// Beacon LED brightness the bench drives, `[r, g, b]` 0–255.
    #[serde(default = "leds_on")]
    pub led_rgb: [u8; 3],
    /// Spheres hidden from a camera by fault injection.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub occluded: Vec<Occlusion>,
    /// Each segment's bend, base first (absent in older recordings).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<SegmentTruth>,
    /// The calibration board, while it is shown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<BoardTruth>,
}

fn leds_on() -> [u8; 3] {
    [255, 255, 255]
}

/// One simulated segment's bend, in [`SimTruth`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SegmentTruth {
    /// Curvature of the backbone, 1/mm.
    pub curvature_per_mm: f64,
    /// Azimuth of the bending direction, degrees counter-clockwise from +x seen
    /// from above, in the segment's base frame (the rig's when the arm above
    /// it is straight).
    pub bend_azimuth_deg: f64,
    /// Angle between the segment's base axis and its end axis, degrees.
    pub bend_deg: f64,
    /// Backbone length, mm.
    pub length_mm: f64,
}

/// `<ns>/sim/control` request: change the simulated rig at run time (fault
/// injection and payload), as a test or a person at `paulctl sim` would.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum SimControl {
    /// Hole a bladder: it leaks from now on.
    Puncture { channel: usize },
    /// A slow leak of `per_s` of the bladder's air per second (0 stops it;
    /// absent: the configured `slow_leak_per_s`).
    Leak {
        channel: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        per_s: Option<f64>,
    },
    /// Hide one sphere from one camera.
    Occlude { camera: String, sphere: Sphere },
    /// Show it again.
    Reveal { camera: String, sphere: Sphere },
    /// Hang this payload at the tip, grams (0 removes it).
    Payload { grams: f64 },
    /// Set the relative std of each valve opening's flow (the rig's
    /// repeatability; 0 makes every opening alike), as `sim.flow_noise`.
    FlowNoise { relative: f64 },
    /// Report the current faults without changing anything.
    Faults,
    /// Show the calibration board (11 × 8 squares of 20 mm) to the cameras,
    /// where `board` says; the cameras then see the board alone.
    ShowBoard { board: BoardPlacement },
    /// Take the board away.
    HideBoard,
}

/// Where [`SimControl::ShowBoard`] puts the board.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "at", rename_all = "snake_case", deny_unknown_fields)]
pub enum BoardPlacement {
    /// Held in front of a camera, as a person does for its intrinsics: its
    /// centre `distance_mm` along the camera's axis, shifted `offset_mm`
    /// (right, down) across its view, tilted `tilt_deg` about the board's x
    /// and y axes and turned `spin_deg` in its own plane.
    Camera {
        camera: String,
        distance_mm: f64,
        offset_mm: [f64; 2],
        tilt_deg: [f64; 2],
        spin_deg: f64,
    },
    /// On the rig's calibration mark, a fixed place of the frame in view of
    /// every camera (the extrinsics); the reply's `board` says where it is.
    Mark,
}

/// Where the board is: board → rig, `p_rig = R(q) p_board + t` (mm; the
/// board's origin at its first inner corner, as OpenCV's object points).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BoardTruth {
    pub quaternion_wxyz: QuatWxyz,
    pub translation_mm: Vec3,
}

/// A sphere hidden from one camera.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Occlusion {
    pub camera: String,
    pub sphere: Sphere,
}

/// `<ns>/sim/control` reply: the faults now in force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimFaults {
    pub ok: bool,
    pub punctured: Vec<usize>,
    /// Channels with a slow leak, and its rate (fraction of the air per second).
    pub leaking: Vec<(usize, f64)>,
    pub occluded: Vec<Occlusion>,
    pub payload_g: f64,
    /// The relative std of each valve opening's flow in force.
    #[serde(default)]
    pub flow_noise: f64,
    /// The calibration board, while it is shown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub board: Option<BoardTruth>,
}

/// What went wrong with a query, machine-readable: the `error` of every
/// `reply_err` (serialised as the snake_case strings below).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// The request is malformed or a field is out of range; `detail` names it.
    BadRequest,
    /// Well-formed, but the rig policy forbids it.
    Refused,
    /// The bench itself refused (its own safety rules).
    BenchRefused,
    /// The bench is not connected.
    Disconnected,
    /// A fault is latched: re-arm first.
    Latched,
    /// An e-stop is latched (a person, or the e-stop input, stopped the
    /// rig): a tool must not re-arm it on its own; a person re-arms.
    Estopped,
    /// The serial link failed while the request ran.
    Link,
    /// The service is shutting down.
    Stopping,
    /// No answer in time.
    Timeout,
    /// Cut short by an e-stop or a vent.
    Vented,
    /// Something the request names does not exist (a file, a camera, a channel).
    NotFound,
    /// Another job holds what the request needs (e.g. a campaign is running).
    Busy,
    /// What the request needs is not there (no data loaded, a service absent).
    Unavailable,
    /// A bug or an I/O failure inside the service.
    Internal,
}

impl ErrorKind {
    /// Whether a job's step failing with this kind ends the whole run (an
    /// experiment, a path), not just the point: stopped, or a service it
    /// needs gone silent.
    pub fn ends_a_run(self) -> bool {
        matches!(self, ErrorKind::Stopping | ErrorKind::Unavailable)
    }
}

impl ErrorKind {
    /// The wire string, e.g. `bad_request`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::BadRequest => "bad_request",
            Self::Refused => "refused",
            Self::BenchRefused => "bench_refused",
            Self::Disconnected => "disconnected",
            Self::Latched => "latched",
            Self::Estopped => "estopped",
            Self::Link => "link",
            Self::Stopping => "stopping",
            Self::Timeout => "timeout",
            Self::Vented => "vented",
            Self::NotFound => "not_found",
            Self::Busy => "busy",
            Self::Unavailable => "unavailable",
            Self::Internal => "internal",
        }
    }
}

impl std::fmt::Display for ErrorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The body of every `reply_err`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ErrorReply {
    /// What kind of failure.
    pub error: ErrorKind,
    /// A human sentence naming the field and the fix.
    pub detail: String,
}

impl ErrorReply {
    pub fn new(error: ErrorKind, detail: impl Into<String>) -> Self {
        Self {
            error,
            detail: detail.into(),
        }
    }

    /// A malformed request; `detail` names the field and the fix.
    pub fn bad_request(detail: impl Into<String>) -> Self {
        Self::new(ErrorKind::BadRequest, detail)
    }
}

impl std::fmt::Display for ErrorReply {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.error, self.detail)
    }
}

impl std::error::Error for ErrorReply {}

/// `<ns>/<service>/info`: what a running service is.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServiceInfo {
    pub service: String,
    pub instance: String,
    pub version: String,
    pub namespace: String,
    pub rig: String,
    /// A short summary of the config sections this service uses.
    pub config: serde_json::Value,
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::DeserializeOwned;

    /// Parses `text`, checks it equals `expected`, and that serialising gives
    /// back the same JSON value as the text.
    fn round_trip<T: Serialize + DeserializeOwned + PartialEq + std::fmt::Debug>(
        text: &str,
        expected: T,
    ) {
        let parsed: T = serde_json::from_str(text).expect("literal parses");
        assert_eq!(parsed, expected);
        let back = serde_json::to_value(&parsed).unwrap();
        let literal: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(back, literal, "serialised form differs from the literal");
    }

    const SPHERES: Spheres = Spheres {
        green: [1.0, 2.0, -390.0],
        red: [11.0, 2.0, -390.0],
        blue: [1.0, 12.0, -390.0],
    };
    const SPHERES_JSON: &str =
        r#"{"green":[1.0,2.0,-390.0],"red":[11.0,2.0,-390.0],"blue":[1.0,12.0,-390.0]}"#;

    #[test]
    fn a_valve_state_changes_phase_on_mode_emptiness_link_or_latch_only() {
        let channel = |mode, fill_ms| ChannelState {
            mode,
            fill_ms,
            budget_left_ms: 1000.0 - fill_ms,
        };
        let exhausting = ValveState {
            connected: true,
            channels: vec![channel(ChannelMode::Exhaust, 300.0); 2],
            ..ValveState::default()
        };
        assert!(!exhausting.all_empty());
        // The air running out, a counter, a stamp: the same phase.
        let mut later = exhausting.clone();
        later.channels[0].fill_ms = 120.0;
        later.stamp_ns = 5;
        later.link.resends = 3;
        assert!(!later.phase_differs(&exhausting));
        // A bladder running empty, a mode, the link, a latch: another phase.
        let mut one_empty = later.clone();
        one_empty.channels[1].fill_ms = 0.2;
        assert!(one_empty.phase_differs(&later));
        let mut held = later.clone();
        held.channels[0].mode = ChannelMode::Hold;
        assert!(held.phase_differs(&later));
        let mut gone = later.clone();
        gone.connected = false;
        assert!(gone.phase_differs(&later));
        let mut latched = later.clone();
        latched.latched_fault = Some("heartbeat lost".into());
        assert!(latched.phase_differs(&later));
        let mut empty = one_empty.clone();
        empty.channels[0].fill_ms = 0.0;
        assert!(empty.all_empty());
        gone.channels = empty.channels.clone();
        assert!(
            !gone.all_empty(),
            "a bench not connected is never known empty"
        );
    }

    #[test]
    fn beacon_pose() {
        let text = format!(
            r#"{{"stamp_ns":1700000000000000000,"seq":7,"valid":false,"reason":"blue lost",
            "position_mm":[1.0,2.0,-390.0],"quaternion_wxyz":[1.0,0.0,0.0,0.0],
            "euler_zyx_deg":[0.0,0.0,0.0],"spheres_mm":{SPHERES_JSON},"reprojection_px":0.4}}"#
        );
        round_trip(
            &text,
            BeaconPose {
                stamp_ns: 1_700_000_000_000_000_000,
                seq: 7,
                valid: false,
                reason: Some("blue lost".into()),
                position_mm: [1.0, 2.0, -390.0],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                euler_zyx_deg: [0.0, 0.0, 0.0],
                spheres_mm: SPHERES,
                reprojection_px: 0.4,
            },
        );
    }

    #[test]
    fn camera_blobs() {
        round_trip(
            r#"{"cam":"cam0","seq":3,"stamp_ns":5,"blobs":[{"color":"red","u":100.5,"v":200.25,"radius_px":6.0,"score":0.9}]}"#,
            CameraBlobs {
                cam: "cam0".into(),
                seq: 3,
                stamp_ns: 5,
                blobs: vec![Blob {
                    color: "red".into(),
                    u: 100.5,
                    v: 200.25,
                    radius_px: 6.0,
                    score: 0.9,
                }],
                parts: Vec::new(),
            },
        );
    }

    #[test]
    fn dataset_sample() {
        let text = format!(
            r#"{{"rig":"sim","dataset":"d1","index":4,"stamp_ns":9,"t_max_ms":1000.0,
            "times_pct":[10.0,0.0,20.0,0.0,0.0,0.0,0.0,0.0,55.5],
            "position_mm":[1.0,2.0,-390.0],"quaternion_wxyz":[1.0,0.0,0.0,0.0],
            "euler_zyx_deg":[0.0,0.0,0.0],"spheres_mm":{SPHERES_JSON},"reprojection_px":0.3,
            "settle_ms":850.0,"meta":{{"pressure_bar":1.2,"temperature_c":21.0,"payload_g":0.0}},
            "source":"generated"}}"#
        );
        round_trip(
            &text,
            DatasetSample {
                rig: "sim".into(),
                dataset: "d1".into(),
                index: 4,
                stamp_ns: 9,
                t_max_ms: 1000.0,
                times_pct: vec![10.0, 0.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 55.5],
                position_mm: [1.0, 2.0, -390.0],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                euler_zyx_deg: [0.0, 0.0, 0.0],
                spheres_mm: SPHERES,
                reprojection_px: 0.3,
                settle_ms: 850.0,
                meta: SampleMeta {
                    pressure_bar: 1.2,
                    temperature_c: 21.0,
                    payload_g: 0.0,
                },
                source: SampleSource::Generated,
            },
        );
    }

    #[test]
    fn dataset_sample_without_source_is_camera_measured() {
        let text = format!(
            r#"{{"rig":"r","dataset":"d","index":0,"stamp_ns":0,"t_max_ms":1000.0,"times_pct":[],
            "position_mm":[0,0,0],"quaternion_wxyz":[1,0,0,0],"euler_zyx_deg":[0,0,0],
            "spheres_mm":{SPHERES_JSON},"reprojection_px":0,"settle_ms":0,
            "meta":{{"pressure_bar":1.2,"temperature_c":20,"payload_g":0}}}}"#
        );
        let s: DatasetSample = serde_json::from_str(&text).unwrap();
        assert_eq!(s.source, SampleSource::Camera);
    }

    #[test]
    fn fk_request_and_reply() {
        round_trip(
            r#"{"times_ms":[0.0,100.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"method":"paper"}"#,
            FkRequest {
                times_ms: vec![0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                method: Some(Method::Paper),
                jacobian: false,
            },
        );
        round_trip(
            r#"{"times_ms":[0.0,100.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],"jacobian":true}"#,
            FkRequest {
                times_ms: vec![0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                method: None,
                jacobian: true,
            },
        );
        round_trip(
            r#"{"position_mm":[1.0,2.0,3.0],"quaternion_wxyz":[1.0,0.0,0.0,0.0],"euler_zyx_deg":[0.0,0.0,0.0],"method":"default","neighbours":[3,9,12]}"#,
            FkReply {
                position_mm: [1.0, 2.0, 3.0],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                euler_zyx_deg: [0.0, 0.0, 0.0],
                method: Method::Default,
                neighbours: vec![3, 9, 12],
                jacobian: None,
            },
        );
        round_trip(
            r#"{"position_mm":[1.0,2.0,3.0],"quaternion_wxyz":[1.0,0.0,0.0,0.0],"euler_zyx_deg":[0.0,0.0,0.0],"method":"default","neighbours":[3],
            "jacobian":{"position_mm_per_ms":[[0.5,-0.25,0.125],[0.0,0.0,0.0]],"rotation_deg_per_ms":[[0.01,0.02,-0.03],[0.0,0.0,0.0]]}}"#,
            FkReply {
                position_mm: [1.0, 2.0, 3.0],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                euler_zyx_deg: [0.0, 0.0, 0.0],
                method: Method::Default,
                neighbours: vec![3],
                jacobian: Some(FkJacobian {
                    position_mm_per_ms: vec![[0.5, -0.25, 0.125], [0.0; 3]],
                    rotation_deg_per_ms: vec![[0.01, 0.02, -0.03], [0.0; 3]],
                }),
            },
        );
        // `jacobian` is a boolean: anything else is refused.
        let err = serde_json::from_str::<FkRequest>(r#"{"times_ms":[],"jacobian":1}"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("boolean"), "{err}");
    }

    #[test]
    fn fk_request_rejects_unknown_field() {
        let err = serde_json::from_str::<FkRequest>(r#"{"times_ms":[],"tims":1}"#).unwrap_err();
        assert!(err.to_string().contains("tims"), "{err}");
    }

    #[test]
    fn ik_request_and_reply() {
        round_trip(
            r#"{"position_mm":[10.0,-5.0,-380.0],"euler_zyx_deg":[0.0,5.0,0.0],"current_times_ms":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0]}"#,
            IkRequest {
                position_mm: [10.0, -5.0, -380.0],
                quaternion_wxyz: None,
                euler_zyx_deg: Some([0.0, 5.0, 0.0]),
                current_times_ms: Some(vec![0.0; 9]),
                method: None,
                mm_per_deg: None,
            },
        );
        round_trip(
            r#"{"times_ms":[0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0],
            "predicted":{"position_mm":[0.0,0.0,-390.0],"quaternion_wxyz":[1.0,0.0,0.0,0.0],"euler_zyx_deg":[0.0,0.0,0.0]},
            "predicted_error_mm":1.5,"reachable":true,"method":"paper"}"#,
            IkReply {
                times_ms: vec![0.0; 9],
                predicted: Pose {
                    position_mm: [0.0, 0.0, -390.0],
                    quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                    euler_zyx_deg: [0.0, 0.0, 0.0],
                },
                predicted_error_mm: 1.5,
                reachable: true,
                method: Method::Paper,
            },
        );
    }

    #[test]
    fn solver_info() {
        round_trip(
            r#"{"samples":1200,"datasets":["sim-1200"],"t_max_ms":1000.0,"methods":["paper","default"]}"#,
            SolverInfo {
                samples: 1200,
                datasets: vec!["sim-1200".into()],
                t_max_ms: 1000.0,
                methods: vec![Method::Paper, Method::Default],
                model: None,
                service: None,
            },
        );
        round_trip(
            r#"{"samples":1300,"datasets":["sim-1200"],"t_max_ms":1000.0,"methods":["paper","default"],
            "model":{"samples":1200,"basis":1200,"rise_ms":38.5,"noise_mm":0.9,"fit_s":2.1}}"#,
            SolverInfo {
                samples: 1300,
                datasets: vec!["sim-1200".into()],
                t_max_ms: 1000.0,
                methods: vec![Method::Paper, Method::Default],
                model: Some(ModelInfo {
                    samples: 1200,
                    basis: 1200,
                    rise_ms: 38.5,
                    noise_mm: 0.9,
                    fit_s: 2.1,
                }),
                service: None,
            },
        );
        round_trip(
            r#"{"samples":3,"datasets":[],"t_max_ms":600.0,"methods":["paper"],
            "service":"solver","instance":"lab1","version":"0.1.0","namespace":"paul","rig":"r","config":{}}"#,
            SolverInfo {
                samples: 3,
                datasets: vec![],
                t_max_ms: 600.0,
                methods: vec![Method::Paper],
                model: None,
                service: Some(ServiceInfo {
                    service: "solver".into(),
                    instance: "lab1".into(),
                    version: "0.1.0".into(),
                    namespace: "paul".into(),
                    rig: "r".into(),
                    config: serde_json::json!({}),
                }),
            },
        );
    }

    #[test]
    fn valve_commands() {
        round_trip(
            r#"{"op":"inflate","channel":4,"ms":250.0}"#,
            ValveCommand::Inflate {
                channel: 4,
                ms: 250.0,
            },
        );
        round_trip(
            r#"{"op":"exhaust","channel":0,"ms":100.0}"#,
            ValveCommand::Exhaust {
                channel: 0,
                ms: 100.0,
            },
        );
        round_trip(
            r#"{"op":"set","times_ms":[100.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0]}"#,
            ValveCommand::Set {
                times_ms: vec![100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            },
        );
        round_trip(r#"{"op":"vent_all"}"#, ValveCommand::VentAll);
        round_trip(r#"{"op":"rearm"}"#, ValveCommand::Rearm);
        round_trip(
            r#"{"op":"led","rgb":[255,0,128]}"#,
            ValveCommand::Led { rgb: [255, 0, 128] },
        );
    }

    #[test]
    fn valve_requests_hold_release_and_holder() {
        round_trip(
            r#"{"op":"hold","holder":"campaign c-3","what":"uniform campaign, 1200 samples","lease_ms":3000.0}"#,
            ValveRequest {
                command: ValveCommand::Hold {
                    what: "uniform campaign, 1200 samples".into(),
                    lease_ms: Some(3000.0),
                },
                holder: Some("campaign c-3".into()),
            },
        );
        round_trip(
            r#"{"op":"hold","holder":"motion"}"#,
            ValveRequest {
                command: ValveCommand::Hold {
                    what: String::new(),
                    lease_ms: None,
                },
                holder: Some("motion".into()),
            },
        );
        round_trip(
            r#"{"op":"release","holder":"motion"}"#,
            ValveRequest::new(ValveCommand::Release, Some("motion")),
        );
        // Every op takes `holder`; without it the JSON is the command's own.
        round_trip(
            r#"{"op":"set","times_ms":[100.0,0.0],"holder":"campaign c-3"}"#,
            ValveRequest::new(
                ValveCommand::Set {
                    times_ms: vec![100.0, 0.0],
                },
                Some("campaign c-3"),
            ),
        );
        round_trip(
            r#"{"op":"vent_all","holder":"x"}"#,
            ValveRequest::new(ValveCommand::VentAll, Some("x")),
        );
        round_trip(
            r#"{"op":"inflate","channel":4,"ms":250.0}"#,
            ValveRequest::from(ValveCommand::Inflate {
                channel: 4,
                ms: 250.0,
            }),
        );
        round_trip(r#"{"op":"rearm"}"#, ValveRequest::from(ValveCommand::Rearm));
        assert_eq!(
            serde_json::to_string(&ValveRequest::new(
                ValveCommand::Set {
                    times_ms: vec![1.0]
                },
                Some("x")
            ))
            .unwrap(),
            r#"{"op":"set","times_ms":[1.0],"holder":"x"}"#
        );
        // An unknown field of a command is still refused, `holder` aside.
        let err =
            serde_json::from_str::<ValveRequest>(r#"{"op":"set","times_ms":[],"holderr":"x"}"#)
                .unwrap_err()
                .to_string();
        assert!(err.contains("holderr"), "{err}");
    }

    #[test]
    fn valve_state_with_its_hold() {
        round_trip(
            r#"{"stamp_ns":12,"connected":true,"channels":[],"times_ms":[],"port":"","faults":[],
            "link":{"resends":0,"rx_corrupt":0,"inferred_completions":0,"handshakes":0,"reconnects":0},
            "hold":{"holder":"campaign c-3","what":"uniform campaign, 1200 samples","since_ns":5,"expires_in_ms":2500.0}}"#,
            ValveState {
                stamp_ns: 12,
                connected: true,
                hold: Some(ValveHold {
                    holder: "campaign c-3".into(),
                    what: "uniform campaign, 1200 samples".into(),
                    since_ns: 5,
                    expires_in_ms: 2500.0,
                }),
                ..ValveState::default()
            },
        );
        // No hold: no field (a state from before holds reads as free).
        let free = serde_json::to_string(&ValveState::default()).unwrap();
        assert!(!free.contains("hold"), "{free}");
    }

    #[test]
    fn valve_command_unknown_op_is_an_error() {
        let err = serde_json::from_str::<ValveCommand>(r#"{"op":"explode"}"#).unwrap_err();
        assert!(err.to_string().contains("explode"), "{err}");
    }

    #[test]
    fn valve_state_and_reply() {
        round_trip(
            r#"{"ok":true,"state":{"stamp_ns":12,"connected":true,"latched_fault":"heartbeat lost",
            "channels":[{"mode":"inflate","fill_ms":120.0,"budget_left_ms":880.0},
                        {"mode":"hold","fill_ms":0.0,"budget_left_ms":1000.0},
                        {"mode":"exhaust","fill_ms":50.0,"budget_left_ms":950.0}],
            "times_ms":[120.0,0.0,0.0],"port":"/dev/paul-bench","problem":"handshaking",
            "faults":["heartbeat lost"],
            "bench":{"uptime_ms":5000,"queued":1,"estop_input":false,"rx_corrupt":2,"rx_dropped":0,"tx_dropped":0},
            "link":{"resends":3,"rx_corrupt":1,"inferred_completions":0,"handshakes":1,"reconnects":0}},
            "steps":[{"channel":0,"mode":"inflate","ms":120,"actual_ms":120},
                     {"channel":2,"mode":"exhaust","ms":73,"actual_ms":72,"inferred":true}]}"#,
            ValveReply {
                ok: true,
                state: ValveState {
                    stamp_ns: 12,
                    connected: true,
                    latched_fault: Some("heartbeat lost".into()),
                    channels: vec![
                        ChannelState {
                            mode: ChannelMode::Inflate,
                            fill_ms: 120.0,
                            budget_left_ms: 880.0,
                        },
                        ChannelState {
                            mode: ChannelMode::Hold,
                            fill_ms: 0.0,
                            budget_left_ms: 1000.0,
                        },
                        ChannelState {
                            mode: ChannelMode::Exhaust,
                            fill_ms: 50.0,
                            budget_left_ms: 950.0,
                        },
                    ],
                    times_ms: vec![120.0, 0.0, 0.0],
                    port: "/dev/paul-bench".into(),
                    problem: Some("handshaking".into()),
                    faults: vec!["heartbeat lost".into()],
                    bench: Some(BenchCounters {
                        uptime_ms: 5000,
                        queued: 1,
                        estop_input: false,
                        rx_corrupt: 2,
                        rx_dropped: 0,
                        tx_dropped: 0,
                    }),
                    link: LinkCounters {
                        resends: 3,
                        rx_corrupt: 1,
                        inferred_completions: 0,
                        handshakes: 1,
                        reconnects: 0,
                    },
                    hold: None,
                },
                steps: vec![
                    ValveStep {
                        channel: 0,
                        mode: ChannelMode::Inflate,
                        ms: 120,
                        actual_ms: 120,
                        inferred: false,
                    },
                    ValveStep {
                        channel: 2,
                        mode: ChannelMode::Exhaust,
                        ms: 73,
                        actual_ms: 72,
                        inferred: true,
                    },
                ],
            },
        );
    }

    #[test]
    fn sim_truth() {
        let text = format!(
            r#"{{"stamp_ns":1,"sim_time_s":0.5,"fills_ms":[0.0,10.0],"position_mm":[1.0,2.0,-390.0],
            "quaternion_wxyz":[1.0,0.0,0.0,0.0],"spheres_mm":{SPHERES_JSON},"payload_g":130.0,"punctured":[4],"led_rgb":[255,255,255]}}"#
        );
        round_trip(
            &text,
            SimTruth {
                stamp_ns: 1,
                sim_time_s: 0.5,
                fills_ms: vec![0.0, 10.0],
                position_mm: [1.0, 2.0, -390.0],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                spheres_mm: SPHERES,
                payload_g: 130.0,
                punctured: vec![4],
                led_rgb: [255, 255, 255],
                occluded: vec![],
                segments: vec![],
                board: None,
            },
        );
    }

    #[test]
    fn sim_control() {
        round_trip(
            r#"{"op":"puncture","channel":4}"#,
            SimControl::Puncture { channel: 4 },
        );
        round_trip(
            r#"{"op":"leak","channel":2,"per_s":0.01}"#,
            SimControl::Leak {
                channel: 2,
                per_s: Some(0.01),
            },
        );
        round_trip(
            r#"{"op":"occlude","camera":"cam0","sphere":"red"}"#,
            SimControl::Occlude {
                camera: "cam0".into(),
                sphere: Sphere::Red,
            },
        );
        round_trip(
            r#"{"op":"payload","grams":155.0}"#,
            SimControl::Payload { grams: 155.0 },
        );
        round_trip(
            r#"{"op":"show_board","board":{"at":"camera","camera":"cam0","distance_mm":600.0,"offset_mm":[10.0,-5.0],"tilt_deg":[20.0,0.0],"spin_deg":5.0}}"#,
            SimControl::ShowBoard {
                board: BoardPlacement::Camera {
                    camera: "cam0".into(),
                    distance_mm: 600.0,
                    offset_mm: [10.0, -5.0],
                    tilt_deg: [20.0, 0.0],
                    spin_deg: 5.0,
                },
            },
        );
        round_trip(
            r#"{"op":"show_board","board":{"at":"mark"}}"#,
            SimControl::ShowBoard {
                board: BoardPlacement::Mark,
            },
        );
        round_trip(r#"{"op":"hide_board"}"#, SimControl::HideBoard);
        round_trip(
            r#"{"op":"flow_noise","relative":0.0}"#,
            SimControl::FlowNoise { relative: 0.0 },
        );
        round_trip(
            r#"{"ok":true,"punctured":[3],"leaking":[[2,0.01]],"occluded":[{"camera":"cam1","sphere":"blue"}],"payload_g":0.0,"flow_noise":0.01}"#,
            SimFaults {
                ok: true,
                punctured: vec![3],
                leaking: vec![(2, 0.01)],
                occluded: vec![Occlusion {
                    camera: "cam1".into(),
                    sphere: Sphere::Blue,
                }],
                payload_g: 0.0,
                flow_noise: 0.01,
                board: None,
            },
        );
    }

    #[test]
    fn error_reply() {
        round_trip(
            r#"{"error":"bad_request","detail":"field `channel`: 12 is out of range 0..9"}"#,
            ErrorReply::new(
                ErrorKind::BadRequest,
                "field `channel`: 12 is out of range 0..9",
            ),
        );
    }

    #[test]
    fn service_info() {
        round_trip(
            r#"{"service":"sim","instance":"lab1","version":"0.1.0","namespace":"paul","rig":"sim-paul","config":{"time_scale":1.0}}"#,
            ServiceInfo {
                service: "sim".into(),
                instance: "lab1".into(),
                version: "0.1.0".into(),
                namespace: "paul".into(),
                rig: "sim-paul".into(),
                config: serde_json::json!({"time_scale": 1.0}),
            },
        );
    }
}
