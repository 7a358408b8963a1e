//! The detector on frames rendered by the virtual cameras: centres against
//! the projected truth, red across hue 0/180, reflections, nothing to find,
//! dimmed LEDs and tracking through a move.

use paul_common::msg::{Sphere, Spheres};
use paul_twin::render::{default_cameras, CameraRenderer, Frame, RenderParams, Scene};

use super::*;

fn renderers() -> Vec<CameraRenderer> {
    default_cameras()
        .into_iter()
        .enumerate()
        .map(|(i, c)| CameraRenderer::new(c, RenderParams::with_seed(11 + i as u64)).unwrap())
        .collect()
}

/// Scene `k` of a set: the three spheres 70 mm apart (apart in both
/// cameras' images, as the detector's precision is judged on whole,
/// unblended discs), around the arm's reach, the body above them.
fn scene(k: u64) -> (Vec<[f64; 3]>, Spheres) {
    let a = k as f64 * 0.5;
    let (x, y) = (120.0 * a.cos(), 120.0 * a.sin());
    let spheres = Spheres {
        green: [x, y, -380.0],
        red: [x + 50.0, y - 50.0, -330.0],
        blue: [x - 50.0, y + 50.0, -300.0],
    };
    let body = (0..=10)
        .map(|i| [x * i as f64 / 10.0, y * i as f64 / 10.0, -30.0 * i as f64])
        .collect();
    (body, spheres)
}

fn render(r: &CameraRenderer, k: u64, led: [u8; 3], seq: u64) -> (Frame, Spheres) {
    let (body, spheres) = scene(k);
    let frame = r.render(&Scene::new(spheres, led, &body), seq).unwrap();
    (frame, spheres)
}

fn truth(r: &CameraRenderer, colour: Sphere, spheres: &Spheres) -> [f64; 2] {
    r.camera().project(colour.centre(spheres)).unwrap()
}

fn error_px(d: &Detection, t: [f64; 2]) -> f64 {
    (d.u - t[0]).hypot(d.v - t[1])
}

fn detect(det: &mut Detector, f: &Frame) -> FrameResult {
    det.detect_bgr(&f.data, f.width, f.height).unwrap()
}

/// Every colour found within `tol` px of its projected centre.
fn assert_on_truth(res: &FrameResult, r: &CameraRenderer, spheres: &Spheres, tol: f64) -> f64 {
    let mut worst: f64 = 0.0;
    for colour in Sphere::ALL {
        let c = res.of(colour);
        let d = c
            .detection
            .unwrap_or_else(|| panic!("{colour:?} not found: {c:?}"));
        let e = error_px(&d, truth(r, colour, spheres));
        assert!(
            e < tol,
            "{colour:?} at ({:.2}, {:.2}), {e:.3} px off",
            d.u,
            d.v
        );
        worst = worst.max(e);
    }
    worst
}

#[test]
fn centres_land_on_the_projected_truth_to_a_fraction_of_a_pixel() {
    let (mut sq, mut n) = (0.0, 0);
    for r in renderers() {
        let mut det = Detector::new(DetectorParams::default());
        for k in 0..6 {
            det.reset();
            let (frame, spheres) = render(&r, k, [255; 3], k);
            let full = detect(&mut det, &frame);
            assert_eq!(full.mode(), Mode::Full);
            assert_on_truth(&full, &r, &spheres, 1.5);
            for c in &full.colours {
                assert_eq!(c.candidates, 1, "{c:?}");
                let e = error_px(&c.detection.unwrap(), truth(&r, c.colour, &spheres));
                sq += e * e;
                n += 1;
            }
            // The same scene again, a new noise draw: found by tracking alone.
            let (frame, _) = render(&r, k, [255; 3], k + 100);
            let tracked = detect(&mut det, &frame);
            assert_eq!(tracked.mode(), Mode::Tracking, "{tracked:?}");
            assert_on_truth(&tracked, &r, &spheres, 1.5);
        }
    }
    let rms = (sq / n as f64).sqrt();
    assert!(rms < 0.45, "RMS centre error {rms:.3} px");
}

#[test]
fn blobs_carry_the_colour_keys_and_sizes() {
    let r = &renderers()[0];
    let (frame, _) = render(r, 1, [255; 3], 0);
    let res = detect(&mut Detector::new(DetectorParams::default()), &frame);
    let blobs = res.blobs();
    let keys: Vec<&str> = blobs.iter().map(|b| b.color.as_str()).collect();
    assert_eq!(keys, ["green", "red", "blue"]);
    for b in &blobs {
        assert!(b.radius_px > 5.0 && b.radius_px < 40.0, "{b:?}");
        // Blue's glow lies partly on the pale arm behind it: that side of
        // its outline is not its own, and its score says so.
        assert!(b.score > 0.5 && b.score <= 1.0, "{b:?}");
    }
}

/// Turns the red sphere's pixels to hues just below 180 (B above G), the
/// other side of the wrap.
fn red_across_the_wrap(frame: &mut Frame, centre: [f64; 2], reach: f64) {
    let (w, h) = (frame.width as i64, frame.height as i64);
    for y in (centre[1] - reach) as i64..=(centre[1] + reach) as i64 {
        for x in (centre[0] - reach) as i64..=(centre[0] + reach) as i64 {
            if x < 0 || y < 0 || x >= w || y >= h {
                continue;
            }
            let i = ((y * w + x) * 3) as usize;
            let px = &mut frame.data[i..i + 3];
            if px[2] > px[1].max(px[0]) {
                px.swap(0, 1);
            }
        }
    }
}

#[test]
fn red_is_found_on_both_sides_of_hue_zero() {
    let r = &renderers()[1];
    let (mut frame, spheres) = render(r, 4, [255; 3], 4);
    let t = truth(r, Sphere::Red, &spheres);
    let plain = detect(&mut Detector::new(DetectorParams::default()), &frame);
    let plain = plain.of(Sphere::Red).detection.unwrap();
    red_across_the_wrap(&mut frame, t, 45.0);
    let hsv = |px: [u8; 3]| {
        let [b, g, r] = px.map(f64::from);
        let (v, m) = (r.max(g).max(b), r.min(g).min(b));
        60.0 * (g - b) / (v - m)
    };
    let centre = frame.bgr(t[0].round() as u32, t[1].round() as u32);
    assert!(
        hsv(centre) < 0.0,
        "the red core now has a hue below 0/above 180: {centre:?}"
    );
    let res = detect(&mut Detector::new(DetectorParams::default()), &frame);
    let d = res
        .of(Sphere::Red)
        .detection
        .expect("red found across the wrap");
    assert!(error_px(&d, [plain.u, plain.v]) < 0.3, "{d:?} vs {plain:?}");
    assert!(error_px(&d, t) < 1.5, "{d:?} vs {t:?}");
    // A red band that does not wrap misses its core.
    let mut params = DetectorParams::default();
    params.bands[1].hue_lo = 0;
    let res = detect(&mut Detector::new(params), &frame);
    if let Some(half) = res.of(Sphere::Red).detection {
        assert!(half.area_px < d.area_px / 2, "{half:?} vs {d:?}");
    }
}

/// Paints a filled ellipse of `bgr` (axes `a`, `b` px, along x and y).
fn paint_ellipse(frame: &mut Frame, c: [f64; 2], a: f64, b: f64, bgr: [u8; 3]) {
    let w = frame.width as usize;
    for y in (c[1] - b).floor() as usize..=(c[1] + b).ceil() as usize {
        for x in (c[0] - a).floor() as usize..=(c[0] + a).ceil() as usize {
            let (dx, dy) = ((x as f64 - c[0]) / a, (y as f64 - c[1]) / b);
            if dx * dx + dy * dy <= 1.0 {
                let i = (y * w + x) * 3;
                frame.data[i..i + 3].copy_from_slice(&bgr);
            }
        }
    }
}

#[test]
fn a_red_reflection_is_counted_and_passed_over() {
    let r = &renderers()[0];
    let (mut frame, _) = render(r, 2, [255; 3], 2);
    let clean = detect(&mut Detector::new(DetectorParams::default()), &frame);
    let d = clean.of(Sphere::Red).detection.unwrap();
    let t = [d.u, d.v];
    // A long glint on a rod of the frame, far from the beacon, and a speck.
    let far = [if t[0] > 960.0 { 300.0 } else { 1600.0 }, 200.0];
    paint_ellipse(&mut frame, far, 60.0, 6.0, [30, 40, 235]);
    paint_ellipse(
        &mut frame,
        [far[0], far[1] + 150.0],
        1.0,
        1.0,
        [30, 40, 235],
    );
    let mut det = Detector::new(DetectorParams::default());
    let res = detect(&mut det, &frame);
    let red = res.of(Sphere::Red);
    assert_eq!(
        red.candidates, 2,
        "the sphere and the glint (the speck is too small): {red:?}"
    );
    assert!(error_px(&red.detection.unwrap(), t) < 0.3);
    assert_eq!(res.of(Sphere::Green).candidates, 1);
    // Tracking looks near the sphere only: the glint is out of sight.
    let res = detect(&mut det, &frame);
    let red = res.of(Sphere::Red);
    assert_eq!((red.mode, red.candidates), (Mode::Tracking, 1));
    // A round reflection right beside the sphere, inside the region: counted,
    // and the real sphere still kept (it is the rounder one).
    let others: Vec<[f64; 2]> = clean
        .detections()
        .filter(|d| d.colour != Sphere::Red)
        .map(|d| [d.u, d.v])
        .collect();
    let beside = [[-70.0, 0.0], [70.0, 0.0], [0.0, -70.0], [0.0, 70.0]]
        .map(|o| [t[0] + o[0], t[1] + o[1]])
        .into_iter()
        .max_by(|a, b| {
            let near = |p: &[f64; 2]| {
                others
                    .iter()
                    .map(|q| (p[0] - q[0]).hypot(p[1] - q[1]))
                    .fold(f64::MAX, f64::min)
            };
            near(a).total_cmp(&near(b))
        })
        .unwrap();
    paint_ellipse(&mut frame, beside, 9.0, 4.0, [30, 40, 235]);
    let red = *detect(&mut det, &frame).of(Sphere::Red);
    assert_eq!(red.candidates, 2, "{red:?}");
    assert!(error_px(&red.detection.unwrap(), t) < 0.3);
}

#[test]
fn no_candidate_means_no_blob_and_a_full_search_until_found() {
    let r = &renderers()[1];
    let mut det = Detector::new(DetectorParams::default());
    let (dark, _) = render(r, 3, [0; 3], 0);
    for _ in 0..2 {
        let res = detect(&mut det, &dark);
        assert!(res.blobs().is_empty(), "{res:?}");
        for c in &res.colours {
            assert_eq!((c.candidates, c.mode), (0, Mode::Full), "{c:?}");
        }
    }
    // Lit again: found at once in the full frame, then tracked.
    let (lit, spheres) = render(r, 3, [255; 3], 1);
    let res = detect(&mut det, &lit);
    assert_eq!(res.mode(), Mode::Full);
    assert_on_truth(&res, r, &spheres, 1.5);
    assert_eq!(detect(&mut det, &lit).mode(), Mode::Tracking);
    // One sphere hidden: the others are still tracked, it is searched whole.
    let (body, spheres) = scene(3);
    let mut scene = Scene::new(spheres, [255; 3], &body);
    scene.occluded = &[Sphere::Blue];
    let res = detect(&mut det, &r.render(&scene, 2).unwrap());
    assert!(res.of(Sphere::Blue).detection.is_none());
    assert_eq!(res.of(Sphere::Blue).mode, Mode::Full);
    assert_eq!(res.of(Sphere::Green).mode, Mode::Tracking);
    assert_eq!(res.blobs().len(), 2);
}

#[test]
fn dimmed_leds_are_still_found_on_their_centres() {
    for r in renderers() {
        for k in [1, 5] {
            let (frame, spheres) = render(&r, k, [77; 3], 3);
            let res = detect(&mut Detector::new(DetectorParams::default()), &frame);
            assert_on_truth(&res, &r, &spheres, 0.6);
        }
    }
}

#[test]
fn tracking_follows_the_arm_through_a_move() {
    let r = &renderers()[0];
    let mut det = Detector::new(DetectorParams::default());
    let mut full = 0;
    for k in 0..40u64 {
        // The spheres sweep 4 mm per frame (120 mm/s at 30 fps).
        let (_, mut spheres) = scene(0);
        for p in [&mut spheres.green, &mut spheres.red, &mut spheres.blue] {
            p[1] -= 4.0 * k as f64;
            p[2] += 1.0 * k as f64;
        }
        let frame = r.render(&Scene::new(spheres, [255; 3], &[]), k).unwrap();
        let res = detect(&mut det, &frame);
        if res.mode() == Mode::Full {
            full += 1;
        }
        assert_on_truth(&res, r, &spheres, 1.5);
    }
    assert_eq!(full, 1, "only the first frame is searched whole");
}

#[test]
fn a_bad_frame_is_refused() {
    let mut det = Detector::new(DetectorParams::default());
    assert!(matches!(
        det.detect_bgr(&[0; 10], 4, 4),
        Err(DetectError::BadSize { .. })
    ));
    let grey = Mat::new_rows_cols_with_default(8, 8, opencv::core::CV_8UC1, 0.into()).unwrap();
    assert!(matches!(det.detect(&grey), Err(DetectError::BadType(_))));
}

/// Whether two results agree (the prefilter searches the same pixels, so
/// only the centroid sums' rounding may differ).
fn assert_same(a: &FrameResult, b: &FrameResult) {
    for (x, y) in a.colours.iter().zip(&b.colours) {
        assert_eq!(
            (x.colour, x.candidates, x.mode),
            (y.colour, y.candidates, y.mode)
        );
        match (x.detection, y.detection) {
            (None, None) => {}
            (Some(p), Some(q)) => {
                assert!(
                    (p.u - q.u).abs() < 1e-9 && (p.v - q.v).abs() < 1e-9,
                    "{p:?} vs {q:?}"
                );
                assert_eq!(
                    (p.area_px, p.score, p.radius_px, p.hidden),
                    (q.area_px, q.score, q.radius_px, q.hidden)
                );
            }
            other => panic!("{other:?}"),
        }
    }
}

#[test]
fn the_prefilter_changes_nothing_but_the_time() {
    let whole = DetectorParams {
        prefilter: false,
        ..DetectorParams::default()
    };
    for r in renderers() {
        let (mut fast, mut slow) = (
            Detector::new(DetectorParams::default()),
            Detector::new(whole.clone()),
        );
        for k in 0..4 {
            for seq in [k, k + 100] {
                let (mut frame, _) = render(&r, k, [255; 3], seq);
                if seq > 100 {
                    // A glint and a speck, far and near.
                    paint_ellipse(&mut frame, [300.0, 200.0], 60.0, 6.0, [30, 40, 235]);
                    paint_ellipse(&mut frame, [1500.0, 900.0], 1.0, 1.0, [30, 235, 40]);
                }
                let (a, b) = (detect(&mut fast, &frame), detect(&mut slow, &frame));
                assert_same(&a, &b);
            }
        }
        let (dim, _) = render(&r, 2, [77; 3], 7);
        assert_same(&detect(&mut fast, &dim), &detect(&mut slow, &dim));
    }
}

/// Where green stands in the scenes built around it.
const GREEN: [f64; 3] = [30.0, -20.0, -320.0];

/// Unit directions at [`GREEN`] as `r`'s camera sees it: across its image
/// (`x` right, `y` down) and along its line of sight (`z`, away).
fn sight(r: &CameraRenderer) -> [[f64; 3]; 3] {
    let cam = r.camera();
    let eye = cam.centre();
    let d: Vec<f64> = (0..3).map(|i| GREEN[i] - eye[i]).collect();
    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    [
        cam.dir_to_rig([1.0, 0.0, 0.0]),
        cam.dir_to_rig([0.0, 1.0, 0.0]),
        [d[0] / n, d[1] / n, d[2] / n],
    ]
}

/// A frame of camera 0 with blue `lateral` mm beside green across the line
/// of sight and 25 mm from it in all (behind it when `behind`), red well
/// apart; no arm.
fn overlapping(r: &CameraRenderer, lateral: f64, behind: bool, led: u8) -> (Frame, Spheres) {
    let green = GREEN;
    let [x, y, z] = sight(r);
    let along = (25.0f64.powi(2) - lateral.powi(2)).sqrt() * if behind { 1.0 } else { -1.0 };
    let spheres = Spheres {
        green,
        red: [0, 1, 2].map(|i| green[i] - 60.0 * y[i]),
        blue: [0, 1, 2].map(|i| green[i] + along * z[i] + lateral * x[i]),
    };
    let frame = r
        .render(&Scene::new(spheres, [led; 3], &[]), lateral as u64)
        .unwrap();
    (frame, spheres)
}

#[test]
fn a_sphere_behind_another_is_centred_on_its_free_outline() {
    let r = &renderers()[0];
    let plain = DetectorParams {
        outline_fit: false,
        ..DetectorParams::default()
    };
    let (mut worst_fit, mut worst_plain): (f64, f64) = (0.0, 0.0);
    for behind in [true, false] {
        // From blue mostly hidden behind green (or hiding it) to just
        // touching.
        for lateral in [12.0, 14.0, 16.0, 18.0, 20.0, 22.0] {
            let (frame, spheres) = overlapping(r, lateral, behind, 255);
            let fit = detect(&mut Detector::new(DetectorParams::default()), &frame);
            let old = detect(&mut Detector::new(plain.clone()), &frame);
            for colour in [Sphere::Green, Sphere::Blue] {
                let t = truth(r, colour, &spheres);
                let (d, o) = (
                    fit.of(colour).detection.unwrap(),
                    old.of(colour).detection.unwrap(),
                );
                assert!(!o.hidden, "{o:?}");
                assert!(
                    d.score < o.score,
                    "the touching side lowers the score: {d:?}"
                );
                worst_fit = worst_fit.max(error_px(&d, t));
                worst_plain = worst_plain.max(error_px(&o, t));
            }
            // Red, well apart, is not touched.
            assert_eq!(fit.of(Sphere::Red), old.of(Sphere::Red));
        }
    }
    assert!(worst_fit < 0.45, "worst centre {worst_fit:.2} px off");
    assert!(
        worst_plain > 2.0,
        "the centroid of what is visible leans off: {worst_plain:.2} px"
    );
}

#[test]
fn whole_spheres_keep_their_centroid() {
    let plain = DetectorParams {
        outline_fit: false,
        ..DetectorParams::default()
    };
    for r in renderers() {
        for (k, led) in [
            (0, 255),
            (1, 255),
            (2, 255),
            (3, 255),
            (4, 255),
            (5, 255),
            (1, 77),
            (5, 77),
        ] {
            let (frame, spheres) = render(&r, k, [led; 3], k);
            let fit = detect(&mut Detector::new(DetectorParams::default()), &frame);
            let old = detect(&mut Detector::new(plain.clone()), &frame);
            for (a, b) in fit.detections().zip(old.detections()) {
                if a.hidden {
                    // Something in front of it (the arm, clutter): centred
                    // on its free outline, within a pixel. (A small notch
                    // barely moves the centroid either: scene 3's blue,
                    // 0.77 px against 0.46.)
                    let t = truth(&r, a.colour, &spheres);
                    assert!(error_px(a, t) < 1.0, "{a:?} vs {b:?}");
                } else {
                    assert!(error_px(a, [b.u, b.v]) < 0.05, "{a:?} vs {b:?}");
                }
            }
            assert_eq!(fit.blobs().len(), 3);
        }
    }
}

#[test]
fn a_spheres_glow_on_a_pale_surface_does_not_pull_its_centre() {
    // Green in front of the pale arm body, whose edge passes beside it at
    // several offsets: its glow on the body is as bright as its disc.
    let r = &renderers()[0];
    let green = GREEN;
    let [x, y, z] = sight(r);
    let spheres = Spheres {
        green,
        red: [0, 1, 2].map(|i| green[i] - 70.0 * y[i]),
        blue: [0, 1, 2].map(|i| green[i] + 70.0 * y[i] + 40.0 * x[i]),
    };
    let unsaturated = DetectorParams {
        sat_floor: 0.0,
        ..DetectorParams::default()
    };
    let (mut worst, mut worst_any_sat): (f64, f64) = (0.0, 0.0);
    for offset in [18.0, 22.0, 26.0, 30.0, 34.0] {
        let body: Vec<[f64; 3]> = (-4..=4)
            .map(|k| {
                let s = 30.0 * f64::from(k);
                [0, 1, 2].map(|i| green[i] + 60.0 * z[i] + offset * x[i] + s * y[i])
            })
            .collect();
        let mut scene = Scene::new(spheres, [255; 3], &body);
        scene.body_radius_mm = 15.0;
        let frame = r.render(&scene, offset as u64).unwrap();
        let t = truth(r, Sphere::Green, &spheres);
        let a = detect(&mut Detector::new(DetectorParams::default()), &frame);
        let b = detect(&mut Detector::new(unsaturated.clone()), &frame);
        let (a, b) = (
            a.of(Sphere::Green).detection.unwrap(),
            b.of(Sphere::Green).detection.unwrap(),
        );
        worst = worst.max(error_px(&a, t));
        worst_any_sat = worst_any_sat.max(error_px(&b, t));
    }
    assert!(worst < 0.3, "worst centre {worst:.2} px off");
    assert!(
        worst_any_sat > 1.0,
        "counting the pale glow leans the centre off: {worst_any_sat:.2} px"
    );
}
