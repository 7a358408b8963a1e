//! Moving the arm through the motion service (`<ns>/motion/*`): the
//! requests any tool sends, the reports it gets back (what `paulctl move
//! --json` and `paulctl path --json` print, what the experiments' reports
//! are built from), the progress published step by step, and its info.

use std::collections::BTreeMap;

use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};

use super::{ErrorStats, EulerZyxDeg, Method, Pose, PoseSource, ServiceInfo, ValveCommand, Vec3};
use crate::shape::Shape;

/// Where a move should take the tip: a position, and optionally an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveTarget {
    pub position_mm: Vec3,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_zyx_deg: Option<EulerZyxDeg>,
}

/// Where the closed loop's Jacobian of the forward model comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))] // a command-line value too
pub enum JacobianSource {
    /// The solver's model, differentiated analytically (`"jacobian": true` on
    /// `<ns>/solver/fk`): one query per step.
    #[default]
    Analytic,
    /// Finite differences of the model's predictions: 1 + n queries per step.
    FiniteDifference,
}

/// How a move or a path is steered: every field may be left out.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Steering {
    /// Correct from the measured pose after the open-loop step.
    pub closed_loop: bool,
    /// Closed loop: stop within this distance of the target, mm.
    pub tol_mm: f64,
    /// Closed loop: most correction steps after the open-loop one.
    pub max_steps: usize,
    /// Where measured poses come from: the cameras' beacon, or (simulated
    /// rig only) the simulated truth.
    pub pose_source: PoseSource,
    /// The solver's method for the inverse kinematics (default: its best model).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// With an orientation target: mm one degree of error counts as (default 1).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mm_per_deg: Option<f64>,
    /// The closed loop's Jacobian: `analytic` (default) or `finite_difference`.
    pub jacobian: JacobianSource,
    /// A move stops when the pose stream, the gateway or the solver is
    /// silent this long, s.
    pub wait_s: f64,
}

impl Default for Steering {
    fn default() -> Self {
        Self {
            closed_loop: false,
            tol_mm: 1.0,
            max_steps: 4,
            pose_source: PoseSource::Beacon,
            method: None,
            mm_per_deg: None,
            jacobian: JacobianSource::Analytic,
            wait_s: 5.0,
        }
    }
}

impl Steering {
    /// What is out of range, naming the field.
    pub fn check(&self) -> Result<(), String> {
        if !(self.tol_mm.is_finite() && self.tol_mm > 0.0) {
            return Err(format!(
                "field `tol_mm`: expected a distance above 0 mm, got {}",
                self.tol_mm
            ));
        }
        if self.max_steps > 20 {
            return Err(format!(
                "field `max_steps`: expected 0 to 20 correction steps, got {}",
                self.max_steps
            ));
        }
        if let Some(w) = self.mm_per_deg.filter(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(format!(
                "field `mm_per_deg`: expected a weight of 0 or more, got {w}"
            ));
        }
        if !(self.wait_s.is_finite() && (0.5..=600.0).contains(&self.wait_s)) {
            return Err(format!(
                "field `wait_s`: expected 0.5 to 600 s, got {}",
                self.wait_s
            ));
        }
        Ok(())
    }
}

/// Fields a request does not know (collected so that the error names them).
pub type Unknown = BTreeMap<String, IgnoredAny>;

/// The first unknown field of a request, as an error naming it.
pub fn unknown_field(unknown: &Unknown, takes: &str) -> Result<(), String> {
    match unknown.keys().next() {
        Some(k) => Err(format!("unknown field `{k}`; the request takes {takes}")),
        None => Ok(()),
    }
}

const STEERING_FIELDS: &str =
    "closed_loop, tol_mm, max_steps, pose_source, method, mm_per_deg, jacobian, wait_s";

/// `<ns>/motion/move` request: one move to `target`. Example:
/// `{"target": {"position_mm": [20, -30, -375]}, "closed_loop": true}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveRequest {
    pub target: MoveTarget,
    /// Move from the current state (the transition factor applies) instead
    /// of venting to zero first, as the dataset's samples were measured.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub from_here: bool,
    #[serde(flatten)]
    pub steer: Steering,
    #[serde(flatten, skip_serializing)]
    pub unknown: Unknown,
}

impl MoveRequest {
    pub fn new(target: MoveTarget, steer: Steering) -> Self {
        Self {
            target,
            from_here: false,
            steer,
            unknown: Unknown::new(),
        }
    }

    /// What is wrong with the request, naming the field.
    pub fn check(&self) -> Result<(), String> {
        unknown_field(
            &self.unknown,
            &format!("target, from_here, {STEERING_FIELDS}"),
        )?;
        self.target.check("target")?;
        self.steer.check()
    }
}

impl MoveTarget {
    /// Finite numbers, or the field that is not.
    pub fn check(&self, field: &str) -> Result<(), String> {
        if self.position_mm.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "field `{field}.position_mm`: expected three finite numbers, got {:?}",
                self.position_mm
            ));
        }
        if let Some(e) = self
            .euler_zyx_deg
            .filter(|e| e.iter().any(|v| !v.is_finite()))
        {
            return Err(format!(
                "field `{field}.euler_zyx_deg`: expected three finite numbers, got {e:?}"
            ));
        }
        Ok(())
    }
}

/// `<ns>/motion/path` request: targets one after another without returning
/// to zero, every one checked with the solver before anything moves; or a
/// shape (`targets` left out), whose outline the report measures the path against.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathRequest {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub targets: Vec<MoveTarget>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<Shape>,
    #[serde(flatten)]
    pub steer: Steering,
    #[serde(flatten, skip_serializing)]
    pub unknown: Unknown,
}

impl PathRequest {
    /// What is wrong with the request, naming the field.
    pub fn check(&self) -> Result<(), String> {
        unknown_field(&self.unknown, &format!("targets, shape, {STEERING_FIELDS}"))?;
        match (&self.shape, self.targets.is_empty()) {
            (None, true) => {
                return Err("field `targets`: expected a list of targets (or a `shape`)".into())
            }
            (Some(_), false) => {
                return Err("fields `targets` and `shape`: give one of them, not both".into())
            }
            (Some(s), true) => s.validate().map_err(|e| format!("field `shape`: {e}"))?,
            (None, false) => {}
        }
        if self.targets.len() > 1000 {
            return Err(format!(
                "field `targets`: at most 1000 targets, got {}",
                self.targets.len()
            ));
        }
        for (i, t) in self.targets.iter().enumerate() {
            t.check(&format!("targets[{i}]"))?;
        }
        self.steer.check()
    }

    /// The targets to visit: the list, or the shape's points.
    pub fn points(&self) -> Vec<MoveTarget> {
        match &self.shape {
            Some(s) => s
                .targets()
                .into_iter()
                .map(|p| MoveTarget {
                    position_mm: p,
                    euler_zyx_deg: None,
                })
                .collect(),
            None => self.targets.clone(),
        }
    }
}

/// `<ns>/motion/path` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PathReport {
    /// One report per point visited, in order (a stopped path ends early).
    pub moves: Vec<MoveReport>,
    /// How many targets the path had.
    pub targets: usize,
    /// Distance from each reached point to its target, mm.
    pub error_mm: Option<ErrorStats>,
    /// With a shape: distance from each reached point to the shape's
    /// outline, mm (how well the shape was drawn).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outline_mm: Option<ErrorStats>,
    /// With a shape: the shape.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<Shape>,
}

/// `<ns>/motion/drive` request: the experiments' step. Vent to zero first
/// (`from_zero`), set `times_ms` under the rig policy, send `commands` as
/// they are (the policy still applies), then measure the settled pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveRequest {
    #[serde(default)]
    pub from_zero: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub times_ms: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub commands: Vec<ValveCommand>,
    /// Measure the settled pose at the end (and check that the bench held
    /// the times it was measured at).
    #[serde(default = "yes")]
    pub measure: bool,
    #[serde(default)]
    pub pose_source: PoseSource,
    #[serde(default = "default_wait_s")]
    pub wait_s: f64,
}

fn yes() -> bool {
    true
}

fn default_wait_s() -> f64 {
    Steering::default().wait_s
}

/// `<ns>/motion/drive` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveReply {
    /// The times the gateway says the arm is at now, ms.
    pub times_ms: Vec<f64>,
    /// The settled pose, when asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<Pose>,
    /// Mean stamp of the settled window, ns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stamp_ns: Option<u64>,
}

/// What one step of a move is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepKind {
    OpenLoop,
    Correction,
    /// The closed loop ended worse than its best step: back to that step's times.
    BackToBest,
}

/// `<ns>/motion/progress`: one step of the running move, as it is measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveProgress {
    /// The job (`move 3`, `path 2`) the step belongs to.
    pub job: String,
    /// With a path: this point, from 0, of `points`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
    pub target: MoveTarget,
    /// Step 0 is the open-loop one.
    pub step: usize,
    pub kind: StepKind,
    /// Where the solver (open loop) or the corrected model (closed loop)
    /// expected these times to land, mm.
    pub predicted_mm: Vec3,
    pub reached: Pose,
    pub error_mm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_deg: Option<f64>,
    pub times_ms: Vec<f64>,
    /// Mean stamp of the settled window, ns.
    pub stamp_ns: u64,
    /// Wall time since the job started, ms.
    pub elapsed_ms: f64,
}

impl ErrorStats {
    /// Mean, median, standard deviation and largest of `errors` (`NaN`s and
    /// a count of 0 for none).
    pub fn of(errors: &[f64]) -> Self {
        let n = errors.len();
        if n == 0 {
            return Self {
                mean: f64::NAN,
                median: f64::NAN,
                std: f64::NAN,
                max: f64::NAN,
                count: 0,
            };
        }
        let mean = errors.iter().sum::<f64>() / n as f64;
        let var = errors.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / n as f64;
        let mut s = errors.to_vec();
        s.sort_by(f64::total_cmp);
        let median = if n % 2 == 1 {
            s[n / 2]
        } else {
            0.5 * (s[n / 2 - 1] + s[n / 2])
        };
        Self {
            mean,
            median,
            std: var.sqrt(),
            max: s[n - 1],
            count: n,
        }
    }
}

/// One finished job, in `<ns>/motion/info`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JobSummary {
    pub job: String,
    /// What was asked, in a few words (`move to 20.0, -30.0, -375.0 closed loop`).
    pub what: String,
    /// How it ended (`tolerance`, `stopped: ...`, an error).
    pub end: String,
    /// Measured steps, all moves of the job together.
    pub steps: usize,
    /// The last step's error (a path: the mean over its points), mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_mm: Option<f64>,
    pub seconds: f64,
}

/// `<ns>/motion/info`: the service, the job in progress, the last ones.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionInfo {
    pub service: ServiceInfo,
    /// The job in progress: its name and what it does.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub running: Option<String>,
    /// The last jobs, oldest first (at most 20).
    pub last: Vec<JobSummary>,
}

/// One state the arm was driven to and the pose measured there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveStep {
    /// The times set, ms.
    pub times_ms: Vec<f64>,
    /// The settled pose measured by the cameras (or the truth, if the move
    /// was told to use it).
    pub reached: Pose,
    /// Distance between target and reached position, mm.
    pub error_mm: f64,
    /// Angle between target and reached orientation, degrees (with an
    /// orientation target).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error_deg: Option<f64>,
    /// Mean stamp of the settled window, ns.
    pub stamp_ns: u64,
    /// `back_to_best` for the step that went back to the best step's times
    /// (absent otherwise).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub back_to_best: bool,
}

/// Why a move ended where it did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "detail")]
pub enum MoveEnd {
    /// Open loop: one step, as asked.
    OpenLoop,
    /// Closed loop: within the tolerance.
    Tolerance,
    /// Closed loop: the last correction did not reduce the error.
    NoImprovement,
    /// Closed loop: the step limit was reached.
    StepLimit,
    /// The solver found no pose within its tolerance of the target: nothing was driven.
    Unreachable,
    /// The move stopped where it was: why (lost pose stream, refused command...).
    Stopped(String),
}

/// One move from start to end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoveReport {
    pub target: MoveTarget,
    /// The solver's prediction for the first set of times.
    pub predicted: Pose,
    pub predicted_error_mm: f64,
    pub reachable: bool,
    /// Step 0 is the open-loop move; later ones are corrections.
    pub steps: Vec<MoveStep>,
    pub end: MoveEnd,
    /// The error kind of a `stopped` end (`stopping`: stopped on
    /// `<ns>/motion/stop`; `unavailable`: a service it needs went silent).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stopped_by: Option<super::ErrorKind>,
}

impl MoveReport {
    /// The last measured step, if any.
    pub fn last(&self) -> Option<&MoveStep> {
        self.steps.last()
    }

    /// The open-loop step (the first), if any.
    pub fn open_loop(&self) -> Option<&MoveStep> {
        self.steps.first()
    }

    /// Correction steps taken after the open-loop one (at most the
    /// request's `max_steps`; the steps back to the best one's times are
    /// not corrections and are counted by [`MoveReport::steps_back`]).
    pub fn corrections(&self) -> usize {
        self.steps
            .iter()
            .skip(1)
            .filter(|s| !s.back_to_best)
            .count()
    }

    /// Steps that went back to the best step's times after the loop ended
    /// worse than it.
    pub fn steps_back(&self) -> usize {
        self.steps.iter().filter(|s| s.back_to_best).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn report_round_trips_and_names_its_end() {
        let pose = Pose {
            position_mm: [1.0, 2.0, -380.0],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            euler_zyx_deg: [0.0, 0.0, 0.0],
        };
        let r = MoveReport {
            target: MoveTarget {
                position_mm: [0.0, 0.0, -380.0],
                euler_zyx_deg: None,
            },
            predicted: pose,
            predicted_error_mm: 0.5,
            reachable: true,
            steps: vec![MoveStep {
                times_ms: vec![0.0; 9],
                reached: pose,
                error_mm: 2.2,
                error_deg: None,
                stamp_ns: 7,
                back_to_best: false,
            }],
            end: MoveEnd::Stopped("poses lost".into()),
            stopped_by: Some(crate::msg::ErrorKind::Unavailable),
        };
        let text = serde_json::to_string(&r).unwrap();
        assert!(
            text.contains(r#""end":{"kind":"stopped","detail":"poses lost"}"#),
            "{text}"
        );
        let back: MoveReport = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.corrections(), 0);
        // Two corrections, then a step back to the best one's times.
        let mut looped = back.clone();
        looped.steps.push(looped.steps[0].clone());
        looped.steps.push(looped.steps[0].clone());
        looped.steps.push(MoveStep {
            back_to_best: true,
            ..looped.steps[0].clone()
        });
        assert_eq!((looped.corrections(), looped.steps_back()), (2, 1));
        let open: MoveEnd = serde_json::from_str(r#"{"kind":"open_loop"}"#).unwrap();
        assert_eq!(open, MoveEnd::OpenLoop);
    }

    #[test]
    fn a_move_request_of_the_target_alone_takes_the_defaults() {
        let r: MoveRequest =
            serde_json::from_str(r#"{"target": {"position_mm": [20, -30, -375]}}"#).unwrap();
        assert_eq!(r.steer, Steering::default());
        assert!(!r.steer.closed_loop && !r.from_here);
        assert_eq!(r.check(), Ok(()));
        let r: MoveRequest = serde_json::from_str(
            r#"{"target": {"position_mm": [20, -30, -375], "euler_zyx_deg": [0, 0, 0]},
                "closed_loop": true, "tol_mm": 0.5, "max_steps": 6, "pose_source": "truth",
                "jacobian": "finite_difference"}"#,
        )
        .unwrap();
        assert!(r.steer.closed_loop);
        assert_eq!(r.steer.max_steps, 6);
        assert_eq!(r.steer.pose_source, PoseSource::Truth);
        assert_eq!(r.steer.jacobian, JacobianSource::FiniteDifference);
        let back: MoveRequest = serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
    }

    #[test]
    fn bad_requests_name_the_field() {
        let r: MoveRequest =
            serde_json::from_str(r#"{"target": {"position_mm": [0, 0, -380]}, "closed": true}"#)
                .unwrap();
        assert!(r.check().unwrap_err().contains("`closed`"));
        let r: MoveRequest =
            serde_json::from_str(r#"{"target": {"position_mm": [0, 0, -380]}, "tol_mm": -1}"#)
                .unwrap();
        assert!(r.check().unwrap_err().contains("`tol_mm`"));
        let e = serde_json::from_str::<MoveRequest>(r#"{"closed_loop": true}"#).unwrap_err();
        assert!(e.to_string().contains("`target`"), "{e}");
        let p: PathRequest = serde_json::from_str(r#"{"closed_loop": true}"#).unwrap();
        assert!(p.check().unwrap_err().contains("`targets`"));
        let p: PathRequest = serde_json::from_str(
            r#"{"shape": {"kind": "square", "size_mm": -5, "center_mm": [0, 0, -380]}}"#,
        )
        .unwrap();
        assert!(p.check().unwrap_err().contains("`shape`"));
    }
}
