//! Moving the arm: what `paulctl move --json` and `paulctl path --json`
//! print, and what the experiments' reports are built from.

use serde::{Deserialize, Serialize};

use super::{EulerZyxDeg, Pose, Vec3};

/// Where a move should take the tip: a position, and optionally an orientation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveTarget {
    pub position_mm: Vec3,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_zyx_deg: Option<EulerZyxDeg>,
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

    /// Correction steps taken after the open-loop one.
    pub fn corrections(&self) -> usize {
        self.steps.len().saturating_sub(1)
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
            }],
            end: MoveEnd::Stopped("poses lost".into()),
        };
        let text = serde_json::to_string(&r).unwrap();
        assert!(
            text.contains(r#""end":{"kind":"stopped","detail":"poses lost"}"#),
            "{text}"
        );
        let back: MoveReport = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        assert_eq!(back.corrections(), 0);
        let open: MoveEnd = serde_json::from_str(r#"{"kind":"open_loop"}"#).unwrap();
        assert_eq!(open, MoveEnd::OpenLoop);
    }
}
