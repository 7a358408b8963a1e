//! Accuracy of the vision pipeline on the simulated rig (issue 7 step 4):
//! calibrate both virtual cameras from rendered checkerboard images, then
//! render 200 random arm poses (sim physics), detect, triangulate and
//! compare with the truth, with the LEDs bright and dimmed to 30 %.
//!
//!     cargo run --release -p paul-vision --example accuracy [-- POSES [CALIBRATION.yaml]]
//!
//! With a second argument the calibration it estimated is written there
//! (OpenCV YAML), e.g. `deploy/calibration-sim.yaml` for the simulated rig.
//!
//! Three detectors side by side: the harness's plain one, the camera
//! service's with its overlap handling off (the brightness-weighted centroid
//! of what is visible), and the camera service's as it runs (a sphere that
//! another's image touches centred on its free outline).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

#[path = "../tests/support/harness.rs"]
mod harness;

use harness::{calibrate_rig, dimmed, measure, Detect, Solve};
use paul_common::msg::{Blob, BlobPart};
use paul_twin::render::{default_cameras, Frame};
use paul_vision::detect;

/// The camera service's detector, every frame searched whole (the poses are
/// unrelated and the cameras take turns).
struct CameraDetector(detect::Detector);

impl CameraDetector {
    fn new(outline_fit: bool) -> CameraDetector {
        CameraDetector(detect::Detector::new(detect::DetectorParams {
            tracking: false,
            outline_fit,
            ..detect::DetectorParams::default()
        }))
    }
}

impl Detect for CameraDetector {
    fn detect(&mut self, frame: &Frame) -> (Vec<Blob>, Vec<BlobPart>) {
        self.0
            .detect_bgr(&frame.data, frame.width, frame.height)
            .map(|r| (r.blobs(), r.parts()))
            .unwrap_or_default()
    }
}

/// `accuracy diag [POSES [LED]]`: the same poses as `measure` (same seed,
/// same order), each sphere's detected centre against its projected truth
/// in each camera, by how its image meets the others'.
fn diagnose(cams: &[paul_twin::render::Camera], n: usize, led: u8) {
    use paul_common::config::SimParams;
    use paul_twin::physics::{Arm, ChannelMode};
    use paul_twin::render::{CameraRenderer, RenderParams, Scene, SphereColor};
    use rand::{Rng, SeedableRng};
    use std::time::Duration;

    let seed = 11u64;
    let params = SimParams::default();
    let renderers: Vec<CameraRenderer> = cams
        .iter()
        .enumerate()
        .map(|(i, c)| {
            CameraRenderer::new(c.clone(), RenderParams::with_seed(seed * 10 + i as u64)).unwrap()
        })
        .collect();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut frame = Frame::new(0, 0);
    let mut det = CameraDetector::new(true);
    // (category, error px or NaN when missed, pose, camera, colour, overlap)
    let mut rows: Vec<(&str, f64, usize, usize, SphereColor, f64)> = Vec::new();
    for k in 0..n {
        let mut arm = Arm::new(&params, 3).unwrap();
        arm.set_quasi_static(true);
        for seg in 0..3 {
            let skip = rng.gen_range(0..3);
            for b in (0..3).filter(|b| *b != skip) {
                let c = seg * 3 + b;
                let t = rng.gen_range(0.0..1000.0);
                let _ = arm.set_valve(c, ChannelMode::Inflate);
                arm.advance(Duration::from_secs_f64(t * 1e-3));
                let _ = arm.set_valve(c, ChannelMode::Hold);
            }
        }
        arm.relax();
        let truth = arm.truth(k as u64);
        let backbone = if std::env::var_os("PAUL_ACCURACY_NO_BODY").is_some() {
            Vec::new()
        } else {
            arm.backbone(12)
        };
        for (ci, r) in renderers.iter().enumerate() {
            let mut scene = Scene::new(truth.spheres_mm, [led; 3], &backbone);
            scene.body_radius_mm = arm.body_radius_mm();
            r.render_into(&scene, k as u64, &mut frame).unwrap();
            let (blobs, _) = det.detect(&frame);
            let cam = r.camera();
            let disc = |s: SphereColor| {
                let c = s.centre(&truth.spheres_mm);
                let p = cam.project(c).unwrap();
                let e = cam.centre();
                let d =
                    ((c[0] - e[0]).powi(2) + (c[1] - e[1]).powi(2) + (c[2] - e[2]).powi(2)).sqrt();
                (p, 10.0 * cam.intrinsics.fx / d, d)
            };
            for s in SphereColor::ALL {
                let (p, r_px, d) = disc(s);
                // The nearest other disc: overlap ratio and whether it is in front.
                let (ratio, front) = SphereColor::ALL
                    .iter()
                    .filter(|o| **o != s)
                    .map(|&o| {
                        let (q, rq, dq) = disc(o);
                        ((p[0] - q[0]).hypot(p[1] - q[1]) / (r_px + rq), dq < d)
                    })
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap();
                let cat = if ratio > 1.4 {
                    "apart"
                } else if ratio > 1.0 {
                    "glow-touching"
                } else if front {
                    "behind another"
                } else {
                    "in front"
                };
                let b = blobs.iter().find(|b| b.color == s.key());
                let err = b.map_or(f64::NAN, |b| (b.u - p[0]).hypot(b.v - p[1]));
                rows.push((cat, err, k, ci, s, ratio));
            }
        }
    }
    println!("{n} poses, LED {led}: detected centre vs projected truth, px");
    for cat in ["apart", "glow-touching", "in front", "behind another"] {
        let all: Vec<f64> = rows.iter().filter(|r| r.0 == cat).map(|r| r.1).collect();
        let found: Vec<f64> = all.iter().copied().filter(|e| e.is_finite()).collect();
        let rms = (found.iter().map(|e| e * e).sum::<f64>() / found.len().max(1) as f64).sqrt();
        let over = found.iter().filter(|e| **e > 0.5).count();
        println!(
            "  {cat:<15} {:4} views: {:4} missed, RMS {rms:.3} px, {over} over 0.5 px, max {:.2}",
            all.len(),
            all.len() - found.len(),
            found.iter().copied().fold(0.0, f64::max)
        );
    }
    rows.sort_by(|a, b| b.1.total_cmp(&a.1));
    println!("  worst:");
    for r in rows.iter().filter(|r| r.1.is_finite()).take(25) {
        println!(
            "    pose {:3} cam{} {:<5} {:<15} overlap ratio {:.2}: {:.2} px",
            r.2,
            r.3,
            r.4.key(),
            r.0,
            r.5,
            r.1
        );
    }
}

fn main() {
    if std::env::args().nth(1).as_deref() == Some("diag") {
        let n = std::env::args()
            .nth(2)
            .and_then(|a| a.parse().ok())
            .unwrap_or(200);
        let led = std::env::args()
            .nth(3)
            .and_then(|a| a.parse().ok())
            .unwrap_or(255);
        diagnose(&default_cameras(), n, led);
        return;
    }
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
    let truth_cal = paul_common::calibration::Calibration {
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
    println!(
        "{n} random arm poses, target (issue 26): >= 99.5 % valid, position <= 0.3 mm RMS, orientation <= 0.5 deg RMS, none valid over 3 mm or 3 deg off"
    );
    for (label, pct) in [("bright", 100.0), ("dimmed 30 %", 30.0)] {
        let runs = [
            ("calibrated, blobs", &cal, Solve::Blobs),
            ("calibrated, model fit", &cal, Solve::Fit),
            ("true cameras, model fit", &truth_cal, Solve::Fit),
        ];
        for (which, c, how) in runs {
            let mut det = CameraDetector::new(true);
            let t0 = std::time::Instant::now();
            let a = measure(&cams, c, n, dimmed(pct), 11, &mut det, how);
            println!(
                "  {label:<12} {which:<24} valid {}/{} ({:.2} %): position {:.3} mm RMS (max {:.2}), orientation {:.3} deg RMS (max {:.2}), {} valid over 3 mm or 3 deg ({:.1} s)",
                a.valid,
                a.poses,
                100.0 * a.valid as f64 / a.poses.max(1) as f64,
                a.position_rms_mm,
                a.position_max_mm,
                a.orientation_rms_deg,
                a.orientation_max_deg,
                a.wrong,
                t0.elapsed().as_secs_f64(),
            );
            for (why, count) in reason_counts(&a.reasons).into_iter().take(4) {
                println!("      {count:4} x {why}");
            }
        }
    }
}

/// The invalid poses' reasons, numbers and camera names left out, most
/// frequent first.
fn reason_counts(reasons: &[String]) -> Vec<(String, usize)> {
    let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
    for r in reasons {
        for part in r.split("; ") {
            let kind: String = part
                .chars()
                .map(|c| {
                    if c.is_ascii_digit() || c == '.' {
                        '#'
                    } else {
                        c
                    }
                })
                .collect();
            let mut kind = kind;
            while kind.contains("##") {
                kind = kind.replace("##", "#");
            }
            *counts.entry(kind).or_default() += 1;
        }
    }
    let mut out: Vec<(String, usize)> = counts.into_iter().collect();
    out.sort_by_key(|c| std::cmp::Reverse(c.1));
    out
}
