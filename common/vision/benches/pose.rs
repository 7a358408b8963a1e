//! `cargo bench -p paul-vision --bench pose`: one 1920×1080 frame pair of
//! the simulated rig (the shipped calibration, the spheres' images
//! overlapping as they nearly always do) to one beacon pose, the blob path
//! (one centre per sphere per camera, triangulated, the beacon refined on
//! those centres) and the model fit started from it, side by side, each
//! with its median time on one core and its error against the truth; and
//! the detection of the pair before either. Two pairs: every sphere placed
//! in both images, and a sphere partly hidden in one. The last line has
//! the figures and the frame period at 60 fps.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed run

use std::time::Instant;

use paul_common::calibration::Calibration;
use paul_common::config::SimParams;
use paul_common::msg::CameraBlobs;
use paul_twin::physics::{Arm, ChannelMode};
use paul_twin::render::{default_cameras, CameraRenderer, Frame, RenderParams, Scene};
use paul_vision::detect::{Detector, DetectorParams};
use paul_vision::matcher::FrameSet;
use paul_vision::pose::{BeaconGeometry, Gates, PoseSolver};
use rand::{Rng, SeedableRng};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The median ms of `f` over `n` runs.
fn time<T>(n: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut times = Vec::with_capacity(n);
    let mut last = None;
    for _ in 0..n {
        let t0 = Instant::now();
        last = Some(std::hint::black_box(f()));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    (median(times), last.unwrap())
}

fn main() {
    opencv::core::set_num_threads(1).unwrap();
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../deploy/calibration-sim.yaml"
    );
    let cal = Calibration::load(std::path::Path::new(path)).unwrap();
    let names = vec!["cam0".to_string(), "cam1".to_string()];
    let params = SimParams::default();
    let solver = PoseSolver::new(
        &cal,
        std::path::Path::new(path),
        &names,
        BeaconGeometry {
            sphere_offset_mm: params.beacon_sphere_offset_mm,
            ..BeaconGeometry::default()
        },
        Gates::default(),
    )
    .unwrap();
    let renderers: Vec<CameraRenderer> = default_cameras()
        .iter()
        .enumerate()
        .map(|(i, cam)| {
            CameraRenderer::new(cam.clone(), RenderParams::with_seed(7 + i as u64)).unwrap()
        })
        .collect();
    // Settled poses from random inflation times, until one where a camera
    // sees a sphere it cannot place (partly behind another): the fit's
    // harder case, from what shows.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut cases = Vec::new();
    for _ in 0..200 {
        let mut arm = Arm::new(&params, 3).unwrap();
        arm.set_quasi_static(true);
        for c in 0..9 {
            if rng.gen_bool(0.6) {
                arm.set_valve(c, ChannelMode::Inflate).unwrap();
                arm.advance(std::time::Duration::from_secs_f64(rng.gen_range(0.0..1.0)));
                arm.set_valve(c, ChannelMode::Hold).unwrap();
            }
        }
        arm.relax();
        let truth = arm.truth(0);
        let body = arm.backbone(12);
        let frames: Vec<Frame> = renderers
            .iter()
            .map(|r| {
                let mut scene = Scene::new(truth.spheres_mm, [255; 3], &body);
                scene.body_radius_mm = arm.body_radius_mm();
                r.render(&scene, 0).unwrap()
            })
            .collect();
        let mut detectors: Vec<Detector> = (0..2)
            .map(|_| Detector::new(DetectorParams::default()))
            .collect();
        let (t_detect, results) = time(50, || {
            frames
                .iter()
                .zip(detectors.iter_mut())
                .map(|(f, d)| d.detect_bgr(&f.data, f.width, f.height).unwrap())
                .collect::<Vec<_>>()
        });
        let hidden = results.iter().any(|r| r.parts().len() > r.blobs().len());
        let whole = results.iter().all(|r| r.blobs().len() == 3);
        let want = if cases.is_empty() { whole } else { hidden };
        if !want {
            continue;
        }
        let set = FrameSet {
            stamp_ns: 1,
            frames: results
                .iter()
                .zip(&names)
                .map(|(r, name)| {
                    let blobs = CameraBlobs {
                        cam: name.clone(),
                        seq: 1,
                        stamp_ns: 1,
                        blobs: r.blobs(),
                        parts: r.parts(),
                    };
                    (name.clone(), Some(blobs))
                })
                .collect(),
        };
        cases.push((t_detect, set, truth));
        if cases.len() == 2 {
            break;
        }
    }
    assert_eq!(
        cases.len(),
        2,
        "a pose with every sphere placed, and one with a sphere partly hidden"
    );
    let mut summary = Vec::new();
    for ((t_detect, set, truth), what) in cases
        .iter()
        .zip(["every sphere placed", "a sphere partly hidden"])
    {
        let off = |p: &paul_common::msg::BeaconPose, truth: &paul_common::msg::SimTruth| {
            let d = paul_common::geometry::distance_mm(p.position_mm, truth.position_mm);
            let want = paul_common::geometry::beacon_orientation(&truth.spheres_mm).unwrap();
            let a = paul_common::geometry::angle_between_deg(
                &paul_common::geometry::quat_from_wxyz(p.quaternion_wxyz),
                &want,
            );
            format!("valid {}, {d:.3} mm and {a:.3} deg off the truth", p.valid)
        };
        let (t_blobs, blob_pose) = time(2000, || solver.solve_blobs(set, 1));
        let (t_fit, fit_pose) = time(2000, || solver.solve(set, 1));
        println!("{what}:");
        println!("  detection of the pair (tracking): {t_detect:8.3} ms");
        println!(
            "  blob path:                        {t_blobs:8.3} ms ({})",
            off(&blob_pose, truth)
        );
        println!(
            "  model fit (blob path included):   {t_fit:8.3} ms ({})",
            off(&fit_pose, truth)
        );
        summary.push(format!(
            "{what}: blob path {t_blobs:.3} ms, model fit {t_fit:.3} ms"
        ));
    }
    println!(
        "one 1080p pair to a pose, one core: {}; frame period at 60 fps 16.7 ms",
        summary.join("; ")
    );
}
