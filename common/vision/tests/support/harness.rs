//! The accuracy harness shared by the `accuracy` example (the figures) and
//! test (a smaller run that asserts the targets): the simulated rig's
//! cameras are calibrated from rendered checkerboard images only (intrinsics
//! from many views, extrinsics from one board at a known place), then random
//! arm poses from the sim physics are rendered, detected, triangulated with
//! that calibration and compared with the truth.
//!
//! The detector is a plug-in ([`Detect`]); [`SimpleDetector`] (HSV band per
//! colour, connected components, the most circular blob, brightness-weighted
//! centroid) stands in until the camera crate's detector is used here.

#![allow(dead_code)]

use std::time::Duration;

use nalgebra::Vector3;
use opencv::core::{Mat, MatTraitConst, Scalar, Vec3b, CV_32S};
use opencv::imgproc;
use paul_common::calibration::Calibration;
use paul_common::config::SimParams;
use paul_common::geometry::{angle_between_deg, beacon_orientation, distance_mm, quat_from_wxyz};
use paul_common::msg::{Blob, BlobPart, CameraBlobs};
use paul_twin::physics::{Arm, ChannelMode as ValveMode};
use paul_twin::render::{
    BoardPose, Camera, CameraRenderer, Checkerboard, Frame, RenderParams, Scene, AIM_POINT,
};
use paul_vision::calibrate::{self, Board};
use paul_vision::matcher::FrameSet;
use paul_vision::pose::{BeaconGeometry, Gates, PoseSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A blob detector on BGR8 frames.
pub trait Detect {
    /// The placed spheres, and what showed of each colour (empty when the
    /// detector does not say: the pose is then the blob path's).
    fn detect(&mut self, frame: &Frame) -> (Vec<Blob>, Vec<BlobPart>);
}

/// HSV band per colour (hue lo, hue hi, wrapping when lo > hi).
const BANDS: [(&str, u8, u8); 3] = [("green", 42, 85), ("red", 168, 12), ("blue", 98, 132)];
const SAT_MIN: f64 = 90.0;
const VAL_MIN: f64 = 60.0;
const WEIGHT_FLOOR: f64 = 0.6;

/// A plain full-frame detector (see the module doc).
#[derive(Default)]
pub struct SimpleDetector;

impl Detect for SimpleDetector {
    fn detect(&mut self, frame: &Frame) -> (Vec<Blob>, Vec<BlobPart>) {
        (detect_simple(frame).unwrap_or_default(), Vec::new())
    }
}

fn detect_simple(frame: &Frame) -> opencv::Result<Vec<Blob>> {
    let img = Mat::new_rows_cols_with_bytes::<Vec3b>(
        frame.height as i32,
        frame.width as i32,
        &frame.data,
    )?;
    let mut hsv = Mat::default();
    imgproc::cvt_color_def(&img, &mut hsv, imgproc::COLOR_BGR2HSV)?;
    let mut out = Vec::new();
    for (key, lo, hi) in BANDS {
        let mut mask = Mat::default();
        let lo_s = |h: u8| Scalar::new(h as f64, SAT_MIN, VAL_MIN, 0.0);
        let hi_s = |h: f64| Scalar::new(h, 255.0, 255.0, 0.0);
        if lo > hi {
            let (mut a, mut b) = (Mat::default(), Mat::default());
            opencv::core::in_range(&hsv, &lo_s(lo), &hi_s(180.0), &mut a)?;
            opencv::core::in_range(&hsv, &lo_s(0), &hi_s(hi as f64), &mut b)?;
            opencv::core::bitwise_or(&a, &b, &mut mask, &opencv::core::no_array())?;
        } else {
            opencv::core::in_range(&hsv, &lo_s(lo), &hi_s(hi as f64), &mut mask)?;
        }
        let (mut labels, mut stats, mut cents) = (Mat::default(), Mat::default(), Mat::default());
        let n = imgproc::connected_components_with_stats(
            &mask,
            &mut labels,
            &mut stats,
            &mut cents,
            8,
            CV_32S,
        )?;
        let mut best: Option<(f64, i32)> = None;
        for l in 1..n {
            let area = *stats.at_2d::<i32>(l, imgproc::CC_STAT_AREA)?;
            let w = *stats.at_2d::<i32>(l, imgproc::CC_STAT_WIDTH)?;
            let h = *stats.at_2d::<i32>(l, imgproc::CC_STAT_HEIGHT)?;
            if !(12..=40_000).contains(&area) {
                continue;
            }
            let d = w.max(h) as f64;
            let score = area as f64 / (std::f64::consts::FRAC_PI_4 * d * d);
            let score = score.min(1.0 / score.max(1e-9));
            if score > 0.45 && best.is_none_or(|(s, _)| score > s) {
                best = Some((score, l));
            }
        }
        let Some((score, l)) = best else { continue };
        let x0 = *stats.at_2d::<i32>(l, imgproc::CC_STAT_LEFT)?;
        let y0 = *stats.at_2d::<i32>(l, imgproc::CC_STAT_TOP)?;
        let w = *stats.at_2d::<i32>(l, imgproc::CC_STAT_WIDTH)?;
        let h = *stats.at_2d::<i32>(l, imgproc::CC_STAT_HEIGHT)?;
        // Brightness-weighted centroid of the core: weights start at
        // WEIGHT_FLOOR of the way from VAL_MIN to the blob's peak, so the
        // glow (and other spheres' glow) does not pull it.
        let value = |x: i32, y: i32| -> opencv::Result<Option<f64>> {
            Ok((*labels.at_2d::<i32>(y, x)? == l).then_some(hsv.at_2d::<Vec3b>(y, x)?[2] as f64))
        };
        let mut peak = VAL_MIN;
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                if let Some(v) = value(x, y)? {
                    peak = peak.max(v);
                }
            }
        }
        let floor = VAL_MIN + WEIGHT_FLOOR * (peak - VAL_MIN);
        let (mut sw, mut su, mut sv) = (0.0, 0.0, 0.0);
        for y in y0..y0 + h {
            for x in x0..x0 + w {
                if let Some(v) = value(x, y)? {
                    let wgt = (v - floor).max(0.0) + 1e-6;
                    sw += wgt;
                    su += wgt * x as f64;
                    sv += wgt * y as f64;
                }
            }
        }
        out.push(Blob {
            color: key.into(),
            u: su / sw,
            v: sv / sw,
            radius_px: (w.max(h) as f64) / 2.0,
            score,
        });
    }
    Ok(out)
}

/// Calibration figures of one camera.
#[derive(Debug, Clone)]
pub struct CalFigures {
    pub name: String,
    pub views: usize,
    pub rms_px: f64,
    pub extrinsic_rms_px: f64,
    /// Estimated minus true focal length, px (diagnostic only).
    pub fx_error_px: f64,
    /// Distance of the estimated camera centre from the true one, mm.
    pub centre_error_mm: f64,
}

/// The board at a known place in the rig frame, seen by every default
/// camera: centred on the cameras' aim point, facing between them.
pub fn extrinsic_board_pose(cams: &[Camera], board: &Checkerboard) -> BoardPose {
    board.on_mark(cams, AIM_POINT)
}

/// Calibrates `cams` (named cam0, cam1, …) from rendered images only.
pub fn calibrate_rig(cams: &[Camera], views: usize, seed: u64) -> (Calibration, Vec<CalFigures>) {
    let board = Checkerboard::default();
    let b = Board::default();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cal = Calibration {
        rig: "sim-accuracy".into(),
        cameras: Vec::new(),
    };
    let mut figs = Vec::new();
    let ext_pose = extrinsic_board_pose(cams, &board);
    for (i, cam) in cams.iter().enumerate() {
        let name = format!("cam{i}");
        let r = CameraRenderer::new(cam.clone(), RenderParams::with_seed(seed + i as u64))
            .expect("camera");
        let mut frame = Frame::new(0, 0);
        let mut found = Vec::new();
        let mut tries = 0;
        while found.len() < views && tries < views * 4 {
            tries += 1;
            let dist = rng.gen_range(450.0..800.0);
            let sx = rng.gen_range(-0.28..0.28) * dist;
            let sy = rng.gen_range(-0.15..0.15) * dist;
            let tilt = [rng.gen_range(-35.0..35.0), rng.gen_range(-35.0..35.0)];
            let pose = board.in_front_of(cam, dist, [sx, sy], tilt, rng.gen_range(-20.0..20.0));
            let view = r
                .render_checkerboard(&board, &pose, tries as u64, &mut frame)
                .expect("render");
            if !view.all_visible {
                continue;
            }
            if let Ok(Some(c)) = calibrate::find_corners(&b, &frame.data, frame.width, frame.height)
            {
                found.push(c);
            }
        }
        let mut c = calibrate::calibrate_intrinsics(&name, &b, &found, cam.width, cam.height)
            .expect("intrinsics");
        // Extrinsics: one still board, a few frames averaged.
        let shots: Vec<Vec<[f64; 2]>> = (0..8)
            .filter_map(|k| {
                r.render_checkerboard(&board, &ext_pose, 1000 + k, &mut frame)
                    .ok()?;
                calibrate::find_corners(&b, &frame.data, frame.width, frame.height).ok()?
            })
            .collect();
        let corners = calibrate::average_corners(&shots).expect("the extrinsic board is seen");
        let e = calibrate::calibrate_extrinsics(
            &c,
            &b,
            &corners,
            (ext_pose.rotation, Vector3::from(ext_pose.translation)),
        )
        .expect("extrinsics");
        figs.push(CalFigures {
            name: name.clone(),
            views: found.len(),
            rms_px: c.rms_px,
            extrinsic_rms_px: e.rms_px,
            fx_error_px: c.camera_matrix[0][0] - cam.intrinsics.fx,
            centre_error_mm: distance_mm(e.position_mm(), cam.centre()),
        });
        c.extrinsics = Some(e);
        cal.cameras.push(c);
    }
    (cal, figs)
}

/// Accuracy over random arm poses.
#[derive(Debug, Clone, Default)]
pub struct Accuracy {
    pub poses: usize,
    pub valid: usize,
    pub position_rms_mm: f64,
    pub orientation_rms_deg: f64,
    pub position_max_mm: f64,
    pub orientation_max_deg: f64,
    /// Valid poses more than 3 mm or 3° off the truth.
    pub wrong: usize,
    pub first_invalid: Option<String>,
    /// Every invalid pose's reason.
    pub reasons: Vec<String>,
}

/// How the poses are solved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Solve {
    /// The placed blobs alone (one centre per sphere and camera).
    Blobs,
    /// The model fit on what showed, started from the blobs.
    Fit,
}

/// Renders `n` random settled arm poses through `cams`, detects, solves
/// with `cal`, compares with the truth. `led` is the LED command (0–255).
pub fn measure(
    cams: &[Camera],
    cal: &Calibration,
    n: usize,
    led: [u8; 3],
    seed: u64,
    detector: &mut dyn Detect,
    how: Solve,
) -> Accuracy {
    let params = SimParams::default();
    let names: Vec<String> = (0..cams.len()).map(|i| format!("cam{i}")).collect();
    let solver = PoseSolver::new(
        cal,
        std::path::Path::new("in-memory"),
        &names,
        BeaconGeometry {
            sphere_offset_mm: params.beacon_sphere_offset_mm,
            ..BeaconGeometry::default()
        },
        Gates::default(),
    )
    .expect("calibrated");
    let renderers: Vec<CameraRenderer> = cams
        .iter()
        .enumerate()
        .map(|(i, c)| {
            CameraRenderer::new(c.clone(), RenderParams::with_seed(seed * 10 + i as u64))
                .expect("camera")
        })
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut frame = Frame::new(0, 0);
    let mut acc = Accuracy::default();
    let (mut sq_p, mut sq_a) = (0.0, 0.0);
    for k in 0..n {
        let mut arm = Arm::new(&params, 3).expect("arm");
        arm.set_quasi_static(true);
        for seg in 0..3 {
            let skip = rng.gen_range(0..3);
            for b in (0..3).filter(|b| *b != skip) {
                let c = seg * 3 + b;
                let t = rng.gen_range(0.0..1000.0);
                let _ = arm.set_valve(c, ValveMode::Inflate);
                arm.advance(Duration::from_secs_f64(t * 1e-3));
                let _ = arm.set_valve(c, ValveMode::Hold);
            }
        }
        arm.relax();
        let truth = arm.truth(k as u64);
        // PAUL_ACCURACY_NO_BODY=1 leaves the arm body out (diagnostic: how
        // much of the error is the body hiding part of a sphere).
        let backbone = if std::env::var_os("PAUL_ACCURACY_NO_BODY").is_some() {
            Vec::new()
        } else {
            arm.backbone(12)
        };
        let frames = renderers
            .iter()
            .zip(&names)
            .map(|(r, name)| {
                let mut scene = Scene::new(truth.spheres_mm, led, &backbone);
                scene.body_radius_mm = arm.body_radius_mm();
                r.render_into(&scene, k as u64, &mut frame).expect("render");
                let (found, parts) = detector.detect(&frame);
                let blobs = CameraBlobs {
                    cam: name.clone(),
                    seq: k as u64,
                    stamp_ns: k as u64,
                    blobs: found,
                    parts,
                };
                if std::env::var_os("PAUL_ACCURACY_DIAG").is_some() && k < 3 {
                    for b in &blobs.blobs {
                        let key = paul_twin::render::SphereColor::from_key(&b.color).expect("colour");
                        let p = r.camera().project(key.centre(&truth.spheres_mm)).expect("in front");
                        eprintln!("pose {k} {name} {}: detected {:.2},{:.2} projected {:.2},{:.2} r {:.1}", b.color, b.u, b.v, p[0], p[1], b.radius_px);
                    }
                }
                (name.clone(), Some(blobs))
            })
            .collect();
        let set = FrameSet {
            stamp_ns: k as u64,
            frames,
        };
        let pose = match how {
            Solve::Blobs => solver.solve_blobs(&set, k as u64),
            Solve::Fit => solver.solve(&set, k as u64),
        };
        acc.poses += 1;
        if !pose.valid {
            let why = pose.reason.clone().unwrap_or_default();
            acc.first_invalid.get_or_insert(why.clone());
            acc.reasons.push(why);
            continue;
        }
        acc.valid += 1;
        let dp = distance_mm(pose.position_mm, truth.position_mm);
        let want = beacon_orientation(&truth.spheres_mm).expect("beacon");
        let da = angle_between_deg(&quat_from_wxyz(pose.quaternion_wxyz), &want);
        sq_p += dp * dp;
        sq_a += da * da;
        acc.position_max_mm = acc.position_max_mm.max(dp);
        acc.orientation_max_deg = acc.orientation_max_deg.max(da);

        if dp > 3.0 || da > 3.0 {
            acc.wrong += 1;
        }
    }
    if acc.valid > 0 {
        acc.position_rms_mm = (sq_p / acc.valid as f64).sqrt();
        acc.orientation_rms_deg = (sq_a / acc.valid as f64).sqrt();
    }
    acc
}

/// The LED command dimmed to `pct` percent.
pub fn dimmed(pct: f64) -> [u8; 3] {
    let v = (255.0 * pct / 100.0).round() as u8;
    [v, v, v]
}
