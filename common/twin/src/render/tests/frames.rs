//! Rendered frames: where the spheres land, LEDs, occlusion (fault injection
//! and by the body), clutter that never looks like a sphere, determinism.

use paul_common::msg::Spheres;

use super::{blob, coloured_pixels};
use crate::render::{
    default_cameras, demo_arm, occluded_for, CameraRenderer, Frame, RenderError, RenderParams,
    Scene, SphereColor,
};

fn renderers() -> Vec<CameraRenderer> {
    default_cameras()
        .into_iter()
        .enumerate()
        .map(|(i, c)| CameraRenderer::new(c, RenderParams::with_seed(7 + i as u64)).unwrap())
        .collect()
}

/// Spheres 50 mm apart in a vertical column at `(x, y)` (so no camera sees
/// one behind another) and a body hanging above them.
fn column(x: f64, y: f64) -> (Vec<[f64; 3]>, Spheres) {
    let body = (0..=20)
        .map(|k| [x * k as f64 / 20.0, y * k as f64 / 20.0, -12.5 * k as f64])
        .collect();
    let spheres = Spheres {
        green: [x, y, -400.0],
        red: [x, y, -350.0],
        blue: [x, y, -300.0],
    };
    (body, spheres)
}

fn projected(r: &CameraRenderer, colour: SphereColor, spheres: &Spheres) -> [f64; 2] {
    r.camera().project(colour.centre(spheres)).unwrap()
}

#[test]
fn sphere_centroids_land_on_their_projected_centres() {
    for r in renderers() {
        for (x, y) in [(0.0, 0.0), (140.0, -120.0), (-150.0, 130.0)] {
            let (body, spheres) = column(x, y);
            let scene = Scene::new(spheres, [255, 255, 255], &body);
            let frame = r.render(&scene, 3).unwrap();
            for colour in SphereColor::ALL {
                let c = projected(&r, colour, &spheres);
                let (n, centroid) = blob(&frame, colour, c, 40.0);
                assert!(n > 200, "{colour:?} has {n} pixels");
                let err = ((centroid[0] - c[0]).powi(2) + (centroid[1] - c[1]).powi(2)).sqrt();
                assert!(
                    err < 1.0,
                    "{colour:?} centroid {centroid:?} vs {c:?}: {err} px"
                );
            }
            assert_eq!(
                coloured_pixels(&frame),
                SphereColor::ALL
                    .iter()
                    .map(|&col| blob(&frame, col, projected(&r, col, &spheres), 40.0).0)
                    .sum::<usize>(),
                "nothing but the spheres passes the colour thresholds"
            );
        }
    }
}

#[test]
fn led_brightness_controls_each_sphere() {
    let (body, spheres) = column(60.0, 80.0);
    for r in renderers() {
        let off = r.render(&Scene::new(spheres, [0, 0, 0], &body), 0).unwrap();
        assert_eq!(coloured_pixels(&off), 0, "LEDs off: no sphere anywhere");
        // Red and blue on, green off.
        let some = r
            .render(&Scene::new(spheres, [255, 0, 255], &body), 0)
            .unwrap();
        for (colour, on) in [
            (SphereColor::Green, false),
            (SphereColor::Red, true),
            (SphereColor::Blue, true),
        ] {
            let (n, _) = blob(&some, colour, projected(&r, colour, &spheres), 40.0);
            assert_eq!(n > 100, on, "{colour:?}: {n} pixels");
        }
        // A dim LED is dimmer: fewer pixels pass a fixed threshold.
        let dim = r
            .render(&Scene::new(spheres, [255, 160, 255], &body), 0)
            .unwrap();
        let full = r
            .render(&Scene::new(spheres, [255, 255, 255], &body), 0)
            .unwrap();
        let c = projected(&r, SphereColor::Green, &spheres);
        let (nd, nf) = (
            blob(&dim, SphereColor::Green, c, 40.0).0,
            blob(&full, SphereColor::Green, c, 40.0).0,
        );
        assert!(nd < nf, "dim {nd} vs full {nf}");
    }
}

#[test]
fn an_occluded_sphere_is_hidden_from_that_camera_only() {
    let (body, spheres) = column(-50.0, 20.0);
    let rs = renderers();
    let mut scene = Scene::new(spheres, [255, 255, 255], &body);
    scene.occluded = &[SphereColor::Red];
    let hidden = rs[0].render(&scene, 1).unwrap();
    let shown = rs[1]
        .render(&Scene::new(spheres, [255, 255, 255], &body), 1)
        .unwrap();
    let (n_hidden, _) = blob(
        &hidden,
        SphereColor::Red,
        projected(&rs[0], SphereColor::Red, &spheres),
        40.0,
    );
    let (n_shown, _) = blob(
        &shown,
        SphereColor::Red,
        projected(&rs[1], SphereColor::Red, &spheres),
        40.0,
    );
    assert_eq!(n_hidden, 0);
    assert!(n_shown > 100);
    let (n_green, _) = blob(
        &hidden,
        SphereColor::Green,
        projected(&rs[0], SphereColor::Green, &spheres),
        40.0,
    );
    assert!(n_green > 100, "the others stay visible");
}

#[test]
fn the_body_hides_a_sphere_behind_it_but_not_one_in_front() {
    let (_, spheres) = column(30.0, -30.0);
    for r in renderers() {
        let eye = r.camera().centre();
        let g = spheres.green;
        // A vertical piece of body 30 % of the way from the sphere to the
        // camera, then the same piece as far behind the sphere.
        let piece = |s: f64| -> Vec<[f64; 3]> {
            let q: [f64; 3] = std::array::from_fn(|k| g[k] + s * (eye[k] - g[k]));
            vec![[q[0], q[1], q[2] + 60.0], [q[0], q[1], q[2] - 60.0]]
        };
        let c = projected(&r, SphereColor::Green, &spheres);
        let front = piece(0.3);
        let behind = piece(-0.3);
        let hidden = r
            .render(&Scene::new(spheres, [255, 255, 255], &front), 0)
            .unwrap();
        let seen = r
            .render(&Scene::new(spheres, [255, 255, 255], &behind), 0)
            .unwrap();
        assert_eq!(blob(&hidden, SphereColor::Green, c, 40.0).0, 0);
        let (n, centroid) = blob(&seen, SphereColor::Green, c, 40.0);
        assert!(n > 200 && (centroid[0] - c[0]).abs() < 1.0 && (centroid[1] - c[1]).abs() < 1.0);
    }
}

#[test]
fn frames_are_deterministic_for_a_seed() {
    let (body, spheres) = demo_arm(30.0, 45.0);
    let scene = Scene::new(spheres, [255, 255, 255], &body);
    let cam = default_cameras()[0].clone();
    let a = CameraRenderer::new(cam.clone(), RenderParams::with_seed(42)).unwrap();
    let b = CameraRenderer::new(cam.clone(), RenderParams::with_seed(42)).unwrap();
    let other = CameraRenderer::new(cam, RenderParams::with_seed(43)).unwrap();
    let fa = a.render(&scene, 5).unwrap();
    let mut fb = Frame::new(1, 1);
    b.render_into(&scene, 5, &mut fb).unwrap();
    assert_eq!(fa, fb, "same seed, same frame: byte-identical");
    assert_eq!(
        (fa.width, fa.height, fa.data.len()),
        (1920, 1080, 1920 * 1080 * 3)
    );
    assert_ne!(
        fa,
        a.render(&scene, 6).unwrap(),
        "each frame has its own noise"
    );
    assert_ne!(
        fa,
        other.render(&scene, 5).unwrap(),
        "another seed, other noise"
    );
}

#[test]
fn bad_scenes_and_parameters_are_refused() {
    let r = &renderers()[0];
    let (body, mut spheres) = demo_arm(0.0, 0.0);
    spheres.red[2] = f64::NAN;
    assert!(matches!(
        r.render(&Scene::new(spheres, [255; 3], &body), 0),
        Err(RenderError::BadScene(_))
    ));
    let mut scene = Scene::new(demo_arm(0.0, 0.0).1, [255; 3], &body);
    scene.sphere_radius_mm = 0.0;
    assert!(r.render(&scene, 0).is_err());
    let params = RenderParams {
        noise_sigma: -1.0,
        ..RenderParams::default()
    };
    assert!(matches!(
        CameraRenderer::new(default_cameras()[0].clone(), params),
        Err(RenderError::BadParam {
            name: "noise_sigma",
            ..
        })
    ));
}

#[test]
fn a_bent_body_is_drawn_without_gaps_and_cut_flat_at_its_ends() {
    let (body, _) = demo_arm(40.0, 150.0);
    let far = [0.0, 0.0, 5000.0];
    let spheres = Spheres {
        green: far,
        red: far,
        blue: far,
    };
    for r in renderers() {
        let frame = r.render(&Scene::new(spheres, [0; 3], &body), 0).unwrap();
        let cam = r.camera();
        // Along the backbone and 10 mm to either side of it (across the
        // image), away from the cut ends, every pixel is silicone-bright,
        // never background.
        let right = cam.dir_to_rig([1.0, 0.0, 0.0]);
        for (k, p) in body.iter().enumerate().skip(3).take(body.len() - 6) {
            for off in [-10.0, 0.0, 10.0] {
                let q: [f64; 3] = std::array::from_fn(|i| p[i] + off * right[i]);
                let px = cam.project(q).unwrap();
                let v = frame.bgr(px[0].round() as u32, px[1].round() as u32);
                assert!(v.iter().all(|&c| c > 90), "point {k} offset {off}: {v:?}");
            }
        }
        // Beyond the tip along the tangent, 8 mm past its end: background.
        let (tip, before) = (body[body.len() - 1], body[body.len() - 2]);
        let beyond: [f64; 3] = std::array::from_fn(|i| tip[i] + 1.6 * (tip[i] - before[i]));
        let px = cam.project(beyond).unwrap();
        let v = frame.bgr(px[0].round() as u32, px[1].round() as u32);
        assert!(v.iter().all(|&c| c < 90), "the tip is cut flat: {v:?}");
    }
}

#[test]
fn occlusions_from_the_truth_message_select_spheres_per_camera() {
    use paul_common::msg::Occlusion;
    let o = |camera: &str, sphere: SphereColor| Occlusion {
        camera: camera.into(),
        sphere,
    };
    let list = [
        o("cam0", SphereColor::Red),
        o("cam1", SphereColor::Green),
        o("cam0", SphereColor::Blue),
        o("cam0", SphereColor::Red),
    ];
    assert_eq!(
        occluded_for("cam0", &list),
        vec![SphereColor::Red, SphereColor::Blue]
    );
    assert_eq!(occluded_for("cam1", &list), vec![SphereColor::Green]);
    assert!(occluded_for("cam2", &list).is_empty());
    assert_eq!(SphereColor::from_key("green"), Some(SphereColor::Green));
}
