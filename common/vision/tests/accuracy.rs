//! The accuracy harness in small: the calibration estimated from rendered
//! checkerboard images only must match the simulator's cameras, and the
//! model fit on what the camera service's detector saw (bright LEDs) beats
//! the blob path: as many poses valid, none wrong, green sphere ≤ 0.3 mm
//! RMS and orientation ≤ 0.6° RMS.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod support;

use paul_common::msg::{Blob, BlobPart};
use paul_twin::render::Frame;
use paul_vision::detect;
use support::harness::{calibrate_rig, dimmed, measure, Detect, Solve};

/// The camera service's detector, every frame searched whole (the poses are
/// unrelated and the cameras take turns).
struct CameraDetector(detect::Detector);

impl Detect for CameraDetector {
    fn detect(&mut self, frame: &Frame) -> (Vec<Blob>, Vec<BlobPart>) {
        self.0
            .detect_bgr(&frame.data, frame.width, frame.height)
            .map(|r| (r.blobs(), r.parts()))
            .unwrap_or_default()
    }
}

#[test]
fn calibration_from_rendered_images_recovers_the_cameras() {
    let cams = paul_twin::render::default_cameras().to_vec();
    let (cal, figs) = calibrate_rig(&cams, 12, 3);
    assert_eq!(cal.cameras.len(), 2);
    for f in &figs {
        assert!(f.rms_px < 0.5 && f.extrinsic_rms_px < 0.5, "{f:?}");
        assert!(f.fx_error_px.abs() < 5.0, "{f:?}");
        assert!(f.centre_error_mm < 2.0, "{f:?}");
    }
}

#[test]
fn the_model_fit_beats_the_blob_path_and_reports_no_wrong_pose() {
    // The figures over 1200 poses, bright and dimmed, come from the
    // accuracy example; a few dozen here, the blob path as the baseline.
    // Some poses leave a sphere hidden from both cameras (behind another
    // sphere or the arm): invalid, never wrong.
    let cams = paul_twin::render::default_cameras().to_vec();
    let (cal, _) = calibrate_rig(&cams, 12, 3);
    let run = |how| {
        let mut det = CameraDetector(detect::Detector::new(detect::DetectorParams {
            tracking: false,
            ..detect::DetectorParams::default()
        }));
        measure(&cams, &cal, 40, dimmed(100.0), 5, &mut det, how)
    };
    let (blobs, fit) = (run(Solve::Blobs), run(Solve::Fit));
    eprintln!("blobs {blobs:?}\nfit {fit:?}");
    assert_eq!(fit.wrong, 0, "{fit:?}");
    assert!(fit.valid >= blobs.valid, "{fit:?} vs {blobs:?}");
    assert!(fit.valid * 10 >= fit.poses * 9, "{fit:?}");
    assert!(fit.position_rms_mm <= 0.3, "{fit:?}");
    assert!(fit.orientation_rms_deg <= 0.6, "{fit:?}");
}
