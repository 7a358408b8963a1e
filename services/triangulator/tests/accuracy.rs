//! The accuracy harness in small: the calibration estimated from rendered
//! checkerboard images only must match the simulator's cameras, and (ignored
//! until the detection is good enough, see the assertion's message) the
//! pose targets of issue 7 with the camera service's detector: green sphere
//! ≤ 0.5 mm RMS, orientation ≤ 1° RMS.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod support;

// The camera service's detector, built from its source (the triangulator
// does not depend on the camera crate).
#[allow(dead_code)]
#[path = "../../camera/src/detect/mod.rs"]
mod detect;

use paul_common::msg::Blob;
use paul_sim::render::Frame;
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
    let cams = paul_sim::render::default_cameras().to_vec();
    let (cal, figs) = calibrate_rig(&cams, 12, 3);
    assert_eq!(cal.cameras.len(), 2);
    for f in &figs {
        assert!(f.rms_px < 0.5 && f.extrinsic_rms_px < 0.5, "{f:?}");
        assert!(f.fx_error_px.abs() < 5.0, "{f:?}");
        assert!(f.centre_error_mm < 2.0, "{f:?}");
    }
}

#[test]
#[ignore = "not met yet (accuracy example, 200 poses, camera detector, rigid refinement on the pixels): bright 150/200 valid, 0.41 mm, 1.25 deg; dimmed 135/200 valid, 0.75 mm, 2.33 deg; the default cameras see the spheres overlapping even at rest: a sphere hidden behind another in one view is recovered from the rigid beacon (less accurate than a triangulated one), a sphere missing for another reason leaves its pose invalid"]
fn calibrated_rig_meets_the_accuracy_targets_bright_and_dimmed() {
    let cams = paul_sim::render::default_cameras().to_vec();
    let (cal, _) = calibrate_rig(&cams, 12, 3);
    let mut det = CameraDetector(detect::Detector::new(detect::DetectorParams {
        tracking: false,
        ..detect::DetectorParams::default()
    }));
    for pct in [100.0, 30.0] {
        let a = measure(&cams, &cal, 15, dimmed(pct), 5, &mut det);
        assert!(a.valid * 10 >= a.poses * 9, "{pct} %: {a:?}");
        assert!(a.position_rms_mm <= 0.5, "{pct} %: {a:?}");
        assert!(a.orientation_rms_deg <= 1.0, "{pct} %: {a:?}");
    }
}
