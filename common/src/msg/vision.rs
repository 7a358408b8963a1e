//! Vision: camera blobs and info, calibration requests (camera, triangulator,
//! `paulctl calibrate`): the board views and the calibrations the
//! triangulator estimates for `paulctl calibrate`.

use serde::{Deserialize, Serialize};

/// `<ns>/camera/<cam>/info` reply: what one camera process is doing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Camera name (`[[cameras]] name`).
    pub cam: String,
    /// `v4l2`, `file` or `sim`.
    pub source: crate::config::CameraSource,
    /// The device, video file or image folder (absent for `sim`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub device: Option<String>,
    /// Whether frames are coming in.
    pub state: CameraState,
    /// Why the source last failed, when it did (the service keeps retrying).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
    /// Times the source was (re)opened after a failure.
    pub reopens: u64,
    /// Size of the last frame, pixels (0 before the first).
    pub width: u32,
    pub height: u32,
    /// Configured frame rate, frames per second.
    pub fps_target: f64,
    /// Frames processed per second, over the last few seconds.
    pub fps: f64,
    /// Frames processed (detected and published) since start.
    pub frames: u64,
    /// Frames dropped since start: older than two frame periods when their
    /// turn came, never processed late.
    pub dropped: u64,
    /// Detector time per frame, over the last frames.
    pub detect_ms: TimingMs,
    /// Frames where every colour was found by tracking, and frames where at
    /// least one colour needed the full frame.
    pub tracking_frames: u64,
    pub full_frames: u64,
    /// Candidate blobs per colour.
    pub candidates: SphereCandidates,
    /// JPEG frames published on `<ns>/camera/<cam>/image`, and their rate.
    pub images: u64,
    pub image_fps: f64,
    /// The calibration file this rig names (`[calibration] file`).
    pub calibration: CalibrationInUse,
}

/// The attachment of each JPEG frame on `<ns>/camera/<cam>/image` (JSON).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CameraImageMeta {
    pub cam: String,
    /// The frame's `seq`, as in its `<ns>/camera/<cam>/blobs`.
    pub seq: u64,
    /// Capture instant (a simulated frame: its truth's stamp).
    pub stamp_ns: u64,
    pub width: u32,
    pub height: u32,
}

/// State of a camera's source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraState {
    /// Opening the source (first time).
    Opening,
    /// Frames arrive.
    Running,
    /// The source failed or is silent; retrying with back-off.
    Retrying,
}

/// Time statistics over a window, ms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct TimingMs {
    pub last: f64,
    pub mean: f64,
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

/// [`CandidateCounts`] of each sphere colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct SphereCandidates {
    pub green: CandidateCounts,
    pub red: CandidateCounts,
    pub blue: CandidateCounts,
}

/// How many candidate blobs (components of plausible size) one colour had.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub struct CandidateCounts {
    /// Frames with no candidate.
    pub none: u64,
    /// Frames with exactly one.
    pub one: u64,
    /// Frames with several (a reflection, clutter).
    pub several: u64,
    /// Frames where the sphere was found.
    pub found: u64,
    /// Candidates in the last frame.
    pub last: u32,
}

/// The calibration a camera reports in `info`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CalibrationInUse {
    /// The file, resolved against the rig file (absent: the rig names none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// Whether the file exists and reads as OpenCV YAML.
    pub readable: bool,
    /// Whether it holds an entry for this camera.
    pub has_camera: bool,
    /// Why not, when it is not usable.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub problem: Option<String>,
}

#[cfg(test)]
mod camera_info_tests {
    use super::*;

    #[test]
    fn camera_info_round_trips() {
        let text = r#"{"cam":"cam0","source":"sim","state":"running","reopens":0,"width":1920,"height":1080,"fps_target":30.0,"fps":29.9,"frames":300,"dropped":1,"detect_ms":{"last":0.3,"mean":0.35,"p50":0.3,"p99":1.2,"max":9.5},"tracking_frames":299,"full_frames":1,"candidates":{"green":{"none":0,"one":300,"several":0,"found":300,"last":1},"red":{"none":0,"one":290,"several":10,"found":300,"last":2},"blue":{"none":300,"one":0,"several":0,"found":0,"last":0}},"images":20,"image_fps":2.0,"calibration":{"file":"/rig/calibration-sim.yaml","readable":false,"has_camera":false,"problem":"no such file"}}"#;
        let info: CameraInfo = serde_json::from_str(text).unwrap();
        assert_eq!(info.state, CameraState::Running);
        assert_eq!(info.candidates.red.several, 10);
        assert_eq!(info.device, None);
        let back: serde_json::Value = serde_json::to_value(&info).unwrap();
        let want: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(back, want);
    }

    #[test]
    fn image_meta_round_trips() {
        let text =
            r#"{"cam":"cam1","seq":7,"stamp_ns":1700000000000000000,"width":1920,"height":1080}"#;
        let meta: CameraImageMeta = serde_json::from_str(text).unwrap();
        assert_eq!(meta.seq, 7);
        assert_eq!(serde_json::to_string(&meta).unwrap(), text);
    }
}

/// `<ns>/triangulator/board` request: find the calibration board in the
/// first image of `camera` stamped at or after `after_ns`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardViewRequest {
    pub camera: String,
    /// Wall-clock ns; an image captured earlier is skipped (the board may
    /// have been elsewhere then).
    #[serde(default)]
    pub after_ns: u64,
}

/// `<ns>/triangulator/board` reply: the board's inner corners in that image,
/// or none when the whole board is not in view.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoardView {
    pub camera: String,
    /// The image's capture stamp, ns.
    pub stamp_ns: u64,
    pub image_width: u32,
    pub image_height: u32,
    /// Sub-pixel corners in the board's row order, px (absent: not found).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub corners_px: Option<Vec<[f64; 2]>>,
}

/// `<ns>/triangulator/intrinsics` request: one camera's lens from views of
/// the board at many places and angles (the corners of each view, as
/// [`BoardView`] gives them). The reply is the camera's
/// [`crate::calibration::CameraCalibration`], without extrinsics; refused when
/// there are too few views or the fit is poor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IntrinsicsRequest {
    pub camera: String,
    pub image_width: u32,
    pub image_height: u32,
    pub views: Vec<Vec<[f64; 2]>>,
}

/// `<ns>/triangulator/extrinsics` request: the camera's pose in the rig frame
/// from still views of the board at `board` (averaged corner by corner). The
/// reply is its [`crate::calibration::Extrinsics`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtrinsicsRequest {
    /// The camera, with its intrinsics.
    pub camera: crate::calibration::CameraCalibration,
    pub views: Vec<Vec<[f64; 2]>>,
    /// Where the board is in the rig frame.
    pub board: super::BoardTruth,
}
