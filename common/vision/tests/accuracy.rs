//! The accuracy harness in small: the calibration estimated from rendered
//! checkerboard images only must match the simulator's cameras, and the
//! pose targets of issue 7 with the camera service's detector and bright
//! LEDs: green sphere ≤ 0.5 mm RMS, orientation ≤ 1° RMS.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod support;

use paul_common::msg::Blob;
use paul_twin::render::Frame;
use paul_vision::detect;
use support::harness::{calibrate_rig, dimmed, measure, Detect};

/// The camera service's detector, every frame searched whole (the poses are
/// unrelated and the cameras take turns).
struct CameraDetector(detect::Detector);

impl Detect for CameraDetector {
    fn detect(&mut self, frame: &Frame) -> Vec<Blob> {
        self.0
            .detect_bgr(&frame.data, frame.width, frame.height)
            .map(|r| r.blobs())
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
fn calibrated_rig_meets_the_accuracy_targets_with_bright_leds() {
    // The figures over 200 poses, bright and dimmed, come from the accuracy
    // example; a few poses here. Some poses leave a sphere hidden from both
    // cameras (behind another sphere or the arm): invalid, never wrong.
    let cams = paul_twin::render::default_cameras().to_vec();
    let (cal, _) = calibrate_rig(&cams, 12, 3);
    let mut det = CameraDetector(detect::Detector::new(detect::DetectorParams {
        tracking: false,
        ..detect::DetectorParams::default()
    }));
    let a = measure(&cams, &cal, 20, dimmed(100.0), 5, &mut det);
    assert!(a.valid * 10 >= a.poses * 8, "{a:?}");
    assert!(a.position_rms_mm <= 0.5, "{a:?}");
    assert!(a.orientation_rms_deg <= 1.0, "{a:?}");
}
