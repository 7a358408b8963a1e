//! Recorder: recording and campaign control, campaign progress (recorder, `paulctl record|campaign`).
//!
//! - `<ns>/recorder/control`: [`RecordControl`] → [`RecordStatus`];
//! - `<ns>/recorder/campaign`: [`CampaignControl`] → [`CampaignStatus`];
//! - `<ns>/recorder/progress`: [`CampaignProgress`], published while a campaign runs.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

/// `<ns>/recorder/control` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum RecordControl {
    /// Record these zenoh key expressions until stopped.
    Start {
        /// Key expressions, e.g. `paul/beacon/pose`, `paul/**`.
        keys: Vec<String>,
        /// Output file or prefix (`.mcap` added, `-NNN` before it when split);
        /// relative to the recorder's `[recorder] dir`. Default: `rec-<time>`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        out: Option<PathBuf>,
        /// Start a new file past this many bytes.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        split_bytes: Option<u64>,
        /// Start a new file after this many seconds.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        split_s: Option<f64>,
    },
    /// Stop the recording and finish its file.
    Stop,
    /// Report what is being recorded.
    Status,
}

/// `<ns>/recorder/control` reply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordStatus {
    pub recording: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    #[serde(default)]
    pub keys: Vec<String>,
    /// Every file of the recording, oldest first; the last is being written.
    #[serde(default)]
    pub files: Vec<PathBuf>,
    /// Messages written over all files.
    pub messages: u64,
    /// Bytes on disk over all files.
    pub bytes: u64,
    /// Why the recording stopped on its own (a full disk, ...).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Which timing a campaign follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))] // a command-line value too
pub enum Protocol {
    /// Event-driven: settle decided from the pose stream.
    #[default]
    Ours,
    /// The paper's host code: fixed pauses, exhaust everything 2 × 1500 ms.
    Paper,
}

/// Where a campaign takes its poses from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))] // a command-line value too
pub enum PoseSource {
    /// `<ns>/beacon/pose`, the triangulated beacon.
    #[default]
    Beacon,
    /// `<ns>/sim/truth`, the simulated rig's ground truth.
    Truth,
}

/// How a campaign decides that the arm has settled (rig time).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SettleParams {
    /// The window the motion is judged over, ms.
    pub window_ms: f64,
    /// Settled when every valid pose of the window lies within this of their mean, mm.
    pub threshold_mm: f64,
    /// Give up waiting after this long, ms.
    pub timeout_ms: f64,
    /// Fewest valid poses a settled window holds.
    pub min_poses: u32,
}

/// How a campaign chooses its time vectors (all under the paper's rules).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))] // a command-line value too
pub enum CampaignStrategy {
    /// Random times, uniform below `t_max_ms`; index `i`'s vector depends on
    /// the seed and `i` alone, so a resumed campaign measures what the first
    /// run would have.
    #[default]
    Uniform,
    /// Asked of the solver (`<ns>/solver/suggest`) a round at a time: where
    /// its model expects to learn most, given every sample it holds (the
    /// campaign's own ones arrive live). A resumed campaign asks anew.
    Adaptive,
}

/// A new campaign.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignRequest {
    /// Time vectors to measure (indices 0..samples).
    pub samples: u64,
    pub t_max_ms: f64,
    pub seed: u64,
    #[serde(default)]
    pub strategy: CampaignStrategy,
    /// Output MCAP file (absolute, or relative to `[recorder] dir`).
    pub out: PathBuf,
    /// Tip payload, g (set on the simulated rig, recorded in every sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub payload_g: Option<f64>,
    #[serde(default)]
    pub protocol: Protocol,
    #[serde(default)]
    pub pose_source: PoseSource,
    /// Dataset id (default: the output file's stem).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset: Option<String>,
    /// Settling rule (default: per pose source).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settle: Option<SettleParams>,
    /// How long to wait for the gateway or the poses before giving up, s (wall).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wait_s: Option<f64>,
}

/// `<ns>/recorder/campaign` request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum CampaignControl {
    Start {
        #[serde(flatten)]
        request: CampaignRequest,
    },
    /// Continue the campaign of this file after a crash or a stop.
    Resume {
        out: PathBuf,
    },
    Stop,
    Status,
}

/// Where a campaign is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CampaignState {
    /// Waiting for a service (see `waiting_for`).
    Waiting,
    Running,
    /// Stopped on request; `resume` continues it.
    Stopped,
    /// Every index measured or discarded.
    Done,
    /// Gave up (see `error`); the file so far stays readable.
    Failed,
}

/// `<ns>/recorder/progress`, and the state in [`CampaignStatus`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignProgress {
    pub id: String,
    pub out: PathBuf,
    pub state: CampaignState,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waiting_for: Option<String>,
    pub protocol: Protocol,
    pub pose_source: PoseSource,
    #[serde(default)]
    pub strategy: CampaignStrategy,
    /// Indices of the campaign.
    pub total: u64,
    /// Samples recorded (in this file, resumed ones included).
    pub recorded: u64,
    /// Indices discarded after a failed detection and its retry.
    pub failures: u64,
    /// Detections retried.
    pub retries: u64,
    /// The index being measured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<u64>,
    /// Rig time spent by this run, s (wall time × the rig's time scale).
    pub rig_s: f64,
    /// Wall time spent by this run, s.
    pub wall_s: f64,
    /// Samples per rig-hour so far in this run.
    pub samples_per_rig_hour: f64,
    /// Wall seconds left at the current rate.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eta_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub stamp_ns: u64,
}

/// `<ns>/recorder/campaign` reply: the current or last campaign, if any.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignStatus {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub campaign: Option<CampaignProgress>,
}

/// The recorder's `info` summary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecorderInfo {
    pub dir: PathBuf,
    pub t_max_ms: f64,
    pub time_scale: f64,
}

/// One event of a campaign's file (`<ns>/recorder/progress` topic in the
/// MCAP, schema `paul.CampaignEvent`): what resume needs besides the samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum CampaignEvent {
    /// An index was given up after a failed detection and its retry.
    Discarded {
        index: u64,
        reason: String,
        stamp_ns: u64,
    },
    /// A (re)started run: the rig time it spent is measured from here.
    Run { stamp_ns: u64, time_scale: f64 },
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T>(text: &str) -> T
    where
        T: Serialize + for<'de> Deserialize<'de> + PartialEq + std::fmt::Debug,
    {
        let v: T = serde_json::from_str(text).unwrap();
        let again: T = serde_json::from_str(&serde_json::to_string(&v).unwrap()).unwrap();
        assert_eq!(v, again);
        v
    }

    #[test]
    fn record_control_round_trips() {
        let v: RecordControl = round_trip(
            r#"{"op":"start","keys":["paul/beacon/pose","paul/valves/state"],"out":"run1","split_bytes":1000000}"#,
        );
        assert_eq!(
            v,
            RecordControl::Start {
                keys: vec!["paul/beacon/pose".into(), "paul/valves/state".into()],
                out: Some("run1".into()),
                split_bytes: Some(1_000_000),
                split_s: None,
            }
        );
        assert_eq!(
            round_trip::<RecordControl>(r#"{"op":"stop"}"#),
            RecordControl::Stop
        );
        assert!(serde_json::from_str::<RecordControl>(r#"{"op":"start","key":[]}"#).is_err());
        let s: RecordStatus = round_trip(
            r#"{"recording":true,"id":"rec-1","keys":["paul/**"],"files":["/r/a-000.mcap"],"messages":5,"bytes":900}"#,
        );
        assert_eq!(s.files, vec![PathBuf::from("/r/a-000.mcap")]);
    }

    #[test]
    fn campaign_control_round_trips() {
        let v: CampaignControl = round_trip(
            r#"{"op":"start","samples":20,"t_max_ms":1000.0,"seed":3,"out":"/tmp/c.mcap","pose_source":"truth","settle":{"window_ms":300,"threshold_mm":0.5,"timeout_ms":8000,"min_poses":3}}"#,
        );
        let CampaignControl::Start { request } = v else {
            panic!("start")
        };
        assert_eq!(request.samples, 20);
        assert_eq!(request.pose_source, PoseSource::Truth);
        assert_eq!(request.protocol, Protocol::Ours);
        assert_eq!(request.settle.unwrap().min_poses, 3);
        assert!(serde_json::from_str::<CampaignControl>(
            r#"{"op":"start","samples":20,"t_max_ms":1000,"seed":3,"out":"c","speed":2}"#
        )
        .is_err());
        assert_eq!(
            round_trip::<CampaignControl>(r#"{"op":"resume","out":"c.mcap"}"#),
            CampaignControl::Resume {
                out: "c.mcap".into()
            }
        );
    }

    #[test]
    fn progress_and_events_round_trip() {
        let p: CampaignStatus = round_trip(
            r#"{"campaign":{"id":"c-1","out":"c.mcap","state":"waiting","waiting_for":"paul/valves/command","protocol":"paper","pose_source":"beacon","total":20,"recorded":3,"failures":1,"retries":2,"index":4,"rig_s":30.5,"wall_s":3.05,"samples_per_rig_hour":354.1,"eta_s":17.0,"stamp_ns":5}}"#,
        );
        let c = p.campaign.unwrap();
        assert_eq!(c.state, CampaignState::Waiting);
        assert_eq!(c.protocol, Protocol::Paper);
        let e: CampaignEvent =
            round_trip(r#"{"event":"discarded","index":7,"reason":"no valid pose","stamp_ns":9}"#);
        assert!(matches!(e, CampaignEvent::Discarded { index: 7, .. }));
        let i: RecorderInfo = round_trip(r#"{"dir":"/r","t_max_ms":1000.0,"time_scale":10.0}"#);
        assert_eq!(i.time_scale, 10.0);
    }
}
