//! Accuracy of the vision pipeline on the simulated rig (issue 7 step 4):
//! calibrate both virtual cameras from rendered checkerboard images, then
//! render 200 random arm poses (sim physics), detect, triangulate and
//! compare with the truth, with the LEDs bright and dimmed to 30 %.
//!
//!     cargo run --release -p paul-triangulator --example accuracy [-- POSES [CALIBRATION.yaml]]
//!
//! With a second argument the calibration it estimated is written there
//! (OpenCV YAML), e.g. `deploy/calibration-sim.yaml` for the simulated rig.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

#[path = "../tests/support/harness.rs"]
mod harness;

use harness::{calibrate_rig, dimmed, measure, SimpleDetector};
use paul_sim::render::default_cameras;

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(200);
    let cams = default_cameras().to_vec();
    let t0 = std::time::Instant::now();
    let (cal, figs) = calibrate_rig(&cams, 20, 7);
    println!(
        "calibration from rendered images ({:.1} s):",
        t0.elapsed().as_secs_f64()
    );
    for f in &figs {
        println!(
            "  {}: {} views, intrinsic RMS {:.3} px, extrinsic RMS {:.3} px; fx off by {:+.2} px, camera centre off by {:.2} mm (vs the simulator's, diagnostic only)",
            f.name, f.views, f.rms_px, f.extrinsic_rms_px, f.fx_error_px, f.centre_error_mm
        );
    }
    if let Some(path) = std::env::args().nth(2) {
        let mut out = cal.clone();
        out.rig = "sim-paul".into();
        match out.save(std::path::Path::new(&path)) {
            Ok(()) => println!("calibration written to {path}"),
            Err(e) => eprintln!("{e}"),
        }
    }
    // Baseline in the same run: the same poses solved with the simulator's
    // own camera parameters (the best any calibration can do).
    let truth_cal = paul_triangulator::calib::Calibration {
        rig: "truth".into(),
        cameras: cams
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut cal = cal.cameras[i].clone();
                cal.camera_matrix = c.camera_matrix();
                cal.distortion = c.distortion.opencv_coeffs().to_vec();
                if let Some(e) = cal.extrinsics.as_mut() {
                    e.rotation = c.rotation;
                    e.translation_mm = c.translation;
                }
                cal
            })
            .collect(),
    };
    println!("{n} random arm poses, target: position <= 0.5 mm RMS, orientation <= 1 deg RMS");
    for (label, pct) in [("bright", 100.0), ("dimmed 30 %", 30.0)] {
        for (which, c) in [
            ("calibrated", &cal),
            ("true cameras (baseline)", &truth_cal),
        ] {
            let a = measure(&cams, c, n, dimmed(pct), 11, &mut SimpleDetector);
            println!(
                "  {label:<12} {which:<24} valid {}/{}: position {:.3} mm RMS (max {:.2}), orientation {:.3} deg RMS{}",
                a.valid,
                a.poses,
                a.position_rms_mm,
                a.position_max_mm,
                a.orientation_rms_deg,
                a.first_invalid.map(|r| format!("; first invalid: {r}")).unwrap_or_default()
            );
        }
    }
}
