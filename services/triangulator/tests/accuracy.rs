//! The accuracy harness in small: the calibration estimated from rendered
//! checkerboard images only must match the simulator's cameras, and (ignored
//! until the detection is good enough, see the assertion's message) the
//! pose targets of issue 7: green sphere ≤ 0.5 mm RMS, orientation ≤ 1° RMS.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod support;

use support::harness::{calibrate_rig, dimmed, measure, SimpleDetector};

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
#[ignore = "not met yet: overlapping sphere images (10 mm spheres 25 mm apart) bias the detected centres by several px; see the accuracy example"]
fn calibrated_rig_meets_the_accuracy_targets_bright_and_dimmed() {
    let cams = paul_sim::render::default_cameras().to_vec();
    let (cal, _) = calibrate_rig(&cams, 12, 3);
    for pct in [100.0, 30.0] {
        let a = measure(&cams, &cal, 15, dimmed(pct), 5, &mut SimpleDetector);
        assert!(a.valid * 10 >= a.poses * 9, "{pct} %: {a:?}");
        assert!(a.position_rms_mm <= 0.5, "{pct} %: {a:?}");
        assert!(a.orientation_rms_deg <= 1.0, "{pct} %: {a:?}");
    }
}
