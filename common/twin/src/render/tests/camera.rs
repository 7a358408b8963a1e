//! The camera model against hand-computed projections and its own inverse.

use nalgebra::Rotation3;

use crate::render::{default_cameras, Camera, Distortion, Intrinsics, RenderError};

fn test_camera(rotation: [[f64; 3]; 3], translation: [f64; 3]) -> Camera {
    Camera {
        width: 1920,
        height: 1080,
        intrinsics: Intrinsics {
            fx: 1000.0,
            fy: 1100.0,
            cx: 960.0,
            cy: 540.0,
        },
        distortion: Distortion {
            k1: -0.1,
            k2: 0.05,
            p1: 0.001,
            p2: -0.002,
            k3: 0.01,
        },
        rotation,
        translation,
    }
}

const IDENTITY: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

fn close(a: [f64; 2], b: [f64; 2], tol: f64) -> bool {
    (a[0] - b[0]).abs() < tol && (a[1] - b[1]).abs() < tol
}

#[test]
fn projects_like_opencv_with_distortion() {
    // x = 0.11, y = 0.03, r² = 0.013; radial = 0.998708472; tangential
    // terms (6.6e-6 − 7.44e-5, 1.48e-5 − 1.32e-5): u = 1000·0.109790132 + 960.
    let cam = test_camera(IDENTITY, [10.0, -20.0, 1000.0]);
    let px = cam.project([100.0, 50.0, 0.0]).unwrap();
    assert!(
        close(px, [1069.7901319167, 572.95913957501], 1e-9),
        "{px:?}"
    );
}

#[test]
fn projects_through_a_rotation() {
    // 90° about z: (10, 20, 0) → camera (−20, 10, 500).
    let r = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
    let cam = test_camera(r, [0.0, 0.0, 500.0]);
    let px = cam.project([10.0, 20.0, 0.0]).unwrap();
    assert!(close(px, [919.9959919968, 562.00220440176], 1e-9), "{px:?}");
    assert!(
        cam.project([0.0, 0.0, -600.0]).is_none(),
        "behind the camera"
    );
}

#[test]
fn undistortion_inverts_distortion() {
    let cam = test_camera(IDENTITY, [0.0; 3]);
    for p in [
        [300.0, -200.0, 900.0],
        [-400.0, 220.0, 800.0],
        [5.0, 3.0, 700.0],
    ] {
        let px = cam.project(p).unwrap();
        let ray = cam.pixel_ray(px[0], px[1]);
        let back = cam.project_camera(ray).unwrap();
        assert!(close(px, back, 1e-9));
        assert!((ray[0] - p[0] / p[2]).abs() < 1e-10 && (ray[1] - p[1] / p[2]).abs() < 1e-10);
    }
}

#[test]
fn look_at_aims_and_keeps_up_up() {
    let i = Intrinsics {
        fx: 1400.0,
        fy: 1400.0,
        cx: 950.0,
        cy: 530.0,
    };
    let eye = [900.0, -300.0, -100.0];
    let target = [0.0, 0.0, -250.0];
    let cam = Camera::look_at(
        eye,
        target,
        [0.0, 0.0, 1.0],
        (1920, 1080),
        i,
        Distortion::NONE,
    )
    .unwrap();
    assert!(close(cam.project(target).unwrap(), [950.0, 530.0], 1e-9));
    let c = cam.centre();
    assert!((0..3).all(|k| (c[k] - eye[k]).abs() < 1e-9));
    let above = cam.project([0.0, 0.0, -150.0]).unwrap();
    assert!(above[1] < 530.0, "a higher point is higher in the image");
    let rot = Rotation3::new(nalgebra::Vector3::from(cam.rvec()));
    assert!(
        (rot.matrix() - cam.rotation_matrix()).norm() < 1e-12,
        "rvec is OpenCV's Rodrigues vector"
    );
    assert!(matches!(
        Camera::look_at(eye, eye, [0.0, 0.0, 1.0], (1920, 1080), i, Distortion::NONE),
        Err(RenderError::BadCamera(_))
    ));
    assert!(Camera::look_at(
        [0.0, 0.0, 500.0],
        target,
        [0.0, 0.0, 1.0],
        (1920, 1080),
        i,
        Distortion::NONE
    )
    .is_err());
}

#[test]
fn default_cameras_see_the_whole_workspace_from_two_sides() {
    let cams = default_cameras();
    for cam in &cams {
        cam.validate().unwrap();
        // The arm's base, and the tip workspace's box with a sphere's margin.
        let mut pts = vec![[0.0, 0.0, 0.0]];
        for x in [-180.0, 180.0] {
            for y in [-180.0, 180.0] {
                for z in [-280.0, -430.0] {
                    pts.push([x, y, z]);
                }
            }
        }
        for p in pts {
            let px = cam.project(p).unwrap();
            assert!(
                px[0] > 40.0 && px[0] < 1880.0 && px[1] > 40.0 && px[1] < 1040.0,
                "{p:?} → {px:?}"
            );
        }
        let c = cam.centre();
        assert!(c[0].abs() > 250.0 || c[1].abs() > 250.0, "outside the cube");
    }
    let axis = |c: &Camera| c.rotation_matrix().row(2).transpose();
    let angle = axis(&cams[0]).angle(&axis(&cams[1])).to_degrees();
    assert!((70.0..110.0).contains(&angle), "views {angle}° apart");
}

#[test]
fn points_far_outside_the_field_do_not_fold_back_into_the_image() {
    // With strong barrel distortion x(1 + k1 x²) turns back beyond x ≈ 1.05:
    // OpenCV's formula puts x = 1.6 (58° off axis) inside the image.
    let mut cam = test_camera(IDENTITY, [0.0, 0.0, 0.0]);
    cam.distortion = Distortion {
        k1: -0.3,
        ..Distortion::NONE
    };
    let far = [1600.0, 0.0, 1000.0];
    let folded = cam.project(far).unwrap();
    assert!(
        cam.in_image(folded),
        "OpenCV's model folds it to {folded:?}"
    );
    assert!(cam.project_in_field(far).is_none());
    let near = [300.0, 100.0, 1000.0];
    assert_eq!(cam.project_in_field(near), cam.project(near));
    assert!(
        cam.field_radius() > 0.9 && cam.field_radius() < 1.3,
        "{}",
        cam.field_radius()
    );
}
