//! The solver on synthetic projections of a known beacon through known
//! cameras (the simulator's default cameras and their distortion): exact
//! input gives the truth; every way a frame set can be bad gives an invalid
//! pose whose reason names the camera and the sphere.

use super::*;
use paul_common::calibration::{Calibration, CameraCalibration, Extrinsics};
use paul_common::geometry::{angle_between_deg, beacon_orientation, quat_from_wxyz};
use paul_common::msg::{Blob, CameraBlobs};
use paul_twin::render::{default_cameras, Camera};

pub(crate) fn calibration_of(name: &str, c: &Camera) -> CameraCalibration {
    CameraCalibration {
        name: name.into(),
        image_width: c.width,
        image_height: c.height,
        camera_matrix: c.camera_matrix(),
        distortion: c.distortion.opencv_coeffs().to_vec(),
        rms_px: 0.0,
        views: 0,
        date: String::new(),
        extrinsics: Some(Extrinsics {
            rotation: c.rotation,
            translation_mm: c.translation,
            rms_px: 0.0,
            date: String::new(),
        }),
    }
}

/// Three cameras: the two defaults and a third from another side.
fn cameras() -> Vec<(String, Camera)> {
    let [a, b] = default_cameras();
    let mut c = b.clone();
    let third = Camera::look_at(
        [-700.0, -650.0, -120.0],
        paul_twin::render::AIM_POINT,
        [0.0, 0.0, 1.0],
        (1920, 1080),
        b.intrinsics,
        b.distortion,
    )
    .unwrap();
    c.rotation = third.rotation;
    c.translation = third.translation;
    vec![("cam0".into(), a), ("cam1".into(), b), ("cam2".into(), c)]
}

fn solver(n: usize) -> PoseSolver {
    let cams = cameras();
    let cal = Calibration {
        rig: "test".into(),
        cameras: cams.iter().map(|(n, c)| calibration_of(n, c)).collect(),
    };
    let names: Vec<String> = cams.iter().take(n).map(|(n, _)| n.clone()).collect();
    PoseSolver::new(
        &cal,
        std::path::Path::new("t.yaml"),
        &names,
        BeaconGeometry {
            sphere_offset_mm: 25.0,
            ..BeaconGeometry::default()
        },
        Gates::default(),
    )
    .unwrap()
}

/// A beacon at `green` turned by Z-Y-X Euler angles (degrees).
fn beacon(green: [f64; 3], euler: [f64; 3]) -> Spheres {
    let q = paul_common::geometry::quat_from_euler_zyx_deg(euler);
    let g = Vector3::from(green);
    let m = BeaconGeometry {
        sphere_offset_mm: 25.0,
        ..BeaconGeometry::default()
    }
    .model();
    Spheres {
        green: g.into(),
        red: (g + q * m[1]).into(),
        blue: (g + q * m[2]).into(),
    }
}

fn frames(spheres: &Spheres, n: usize, stamp_ns: u64) -> FrameSet {
    let frames = cameras()
        .into_iter()
        .take(n)
        .map(|(name, cam)| {
            let blobs = SPHERES
                .iter()
                .zip([spheres.green, spheres.red, spheres.blue])
                .map(|(k, p)| {
                    let px = cam.project(p).unwrap();
                    Blob {
                        color: k.to_string(),
                        u: px[0],
                        v: px[1],
                        radius_px: 12.0,
                        score: 1.0,
                    }
                })
                .collect();
            let f = CameraBlobs {
                cam: name.clone(),
                seq: 1,
                stamp_ns,
                blobs,
                parts: Vec::new(),
            };
            (name, Some(f))
        })
        .collect();
    FrameSet { stamp_ns, frames }
}

fn blobs_of<'a>(set: &'a mut FrameSet, cam: &str) -> &'a mut Vec<Blob> {
    &mut set
        .frames
        .iter_mut()
        .find(|(n, _)| n == cam)
        .and_then(|(_, f)| f.as_mut())
        .unwrap()
        .blobs
}

#[test]
fn exact_projections_give_the_true_pose() {
    for (green, euler) in [
        ([0.0, 0.0, -390.0], [0.0, 0.0, 0.0]),
        ([120.0, -80.0, -330.0], [35.0, -20.0, 15.0]),
        ([-150.0, 60.0, -300.0], [-100.0, 30.0, -25.0]),
    ] {
        let truth = beacon(green, euler);
        for n in [2, 3] {
            let pose = solver(n).solve(&frames(&truth, n, 7), 3);
            assert!(pose.valid, "{n} cameras: {:?}", pose.reason);
            assert_eq!((pose.stamp_ns, pose.seq), (7, 3));
            assert!(
                paul_common::geometry::distance_mm(pose.position_mm, green) < 1e-3,
                "{pose:?}"
            );
            let q = quat_from_wxyz(pose.quaternion_wxyz);
            let want = beacon_orientation(&truth).unwrap();
            assert!(angle_between_deg(&q, &want) < 1e-3, "{pose:?}");
            let e = paul_common::geometry::euler_zyx_deg(&want);
            for (got, want) in pose.euler_zyx_deg.iter().zip(e) {
                assert!((got - want).abs() < 1e-3);
            }
            assert!(pose.reprojection_px < 1e-3);
        }
    }
}

#[test]
fn a_sphere_lost_by_one_of_two_cameras_names_both() {
    let truth = beacon([20.0, 10.0, -380.0], [10.0, 0.0, 0.0]);
    let mut set = frames(&truth, 2, 1);
    blobs_of(&mut set, "cam0").retain(|b| b.color != "red");
    let pose = solver(2).solve(&set, 0);
    assert!(!pose.valid);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("red") && why.contains("cam0") && why.contains("cam1 only"),
        "{why}"
    );
    // What could be measured still is.
    assert!(paul_common::geometry::distance_mm(pose.position_mm, truth.green) < 1e-3);
}

#[test]
fn three_cameras_survive_one_lost_sphere_and_one_lost_camera() {
    let truth = beacon([-40.0, 30.0, -360.0], [-30.0, 10.0, 5.0]);
    let mut set = frames(&truth, 3, 1);
    blobs_of(&mut set, "cam2").retain(|b| b.color != "blue");
    assert!(solver(3).solve(&set, 0).valid);
    let mut set = frames(&truth, 3, 1);
    set.frames[1].1 = None;
    let pose = solver(3).solve(&set, 0);
    assert!(!pose.valid, "a camera gone is reported");
    assert!(pose.reason.unwrap().contains("cam1: no frame"));
    // Two cameras gone of two: named.
    let mut set = frames(&truth, 2, 1);
    set.frames[1].1 = None;
    let pose = solver(2).solve(&set, 0);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("cam1: no frame") && why.contains("seen by cam0 only"),
        "{why}"
    );
}

#[test]
fn a_wrong_blob_is_over_the_gate_and_named() {
    let truth = beacon([0.0, 0.0, -390.0], [0.0, 0.0, 0.0]);
    let mut set = frames(&truth, 2, 1);
    for b in blobs_of(&mut set, "cam1")
        .iter_mut()
        .filter(|b| b.color == "blue")
    {
        b.v += 30.0;
    }
    let pose = solver(2).solve(&set, 0);
    assert!(!pose.valid);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("blue") && why.contains("gate") && why.contains("cam1"),
        "{why}"
    );
}

#[test]
fn with_three_cameras_one_bad_view_is_left_out() {
    let truth = beacon([10.0, 0.0, -390.0], [20.0, 0.0, 0.0]);
    let mut set = frames(&truth, 3, 1);
    for b in blobs_of(&mut set, "cam2")
        .iter_mut()
        .filter(|b| b.color == "green")
    {
        b.v += 40.0;
    }
    let pose = solver(3).solve(&set, 0);
    assert!(pose.valid, "{:?}", pose.reason);
    assert!(paul_common::geometry::distance_mm(pose.position_mm, truth.green) < 1e-3);
}

#[test]
fn a_reflection_far_off_is_resolved_and_a_close_rival_is_ambiguous() {
    let truth = beacon([0.0, 0.0, -390.0], [0.0, 0.0, 0.0]);
    // A red reflection elsewhere in cam0's image: no ray of cam1 meets it.
    let mut set = frames(&truth, 2, 1);
    blobs_of(&mut set, "cam0").push(Blob {
        color: "red".into(),
        u: 300.0,
        v: 900.0,
        radius_px: 10.0,
        score: 0.5,
    });
    let pose = solver(2).solve(&set, 0);
    assert!(pose.valid, "{:?}", pose.reason);
    // A second red source at another real point both cameras see: two
    // consistent triangulations, nothing tells them apart.
    let ghost = [60.0, -60.0, -250.0];
    let mut set = frames(&truth, 2, 1);
    for (name, cam) in cameras().into_iter().take(2) {
        let px = cam.project(ghost).unwrap();
        blobs_of(&mut set, &name).push(Blob {
            color: "red".into(),
            u: px[0],
            v: px[1],
            radius_px: 10.0,
            score: 0.5,
        });
    }
    let pose = solver(2).solve(&set, 0);
    assert!(!pose.valid);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("red: ambiguous") && why.contains("cam0"),
        "{why}"
    );
}

#[test]
fn a_misplaced_sphere_fails_the_geometry_gate() {
    let mut truth = beacon([0.0, 0.0, -390.0], [0.0, 0.0, 0.0]);
    truth.red[0] += 12.0;
    let pose = solver(2).solve(&frames(&truth, 2, 1), 0);
    assert!(!pose.valid);
    assert!(pose.reason.unwrap().contains("geometry"));
}

#[test]
fn a_camera_without_extrinsics_is_refused_by_name() {
    let mut cal = Calibration {
        rig: "t".into(),
        cameras: cameras()
            .iter()
            .map(|(n, c)| calibration_of(n, c))
            .collect(),
    };
    cal.cameras[1].extrinsics = None;
    let names = ["cam0".to_string(), "cam1".to_string(), "cam7".to_string()];
    let e = PoseSolver::new(
        &cal,
        std::path::Path::new("x.yaml"),
        &names[..2],
        BeaconGeometry {
            sphere_offset_mm: 25.0,
            ..BeaconGeometry::default()
        },
        Gates::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("cam1") && e.to_string().contains("extrinsics"),
        "{e}"
    );
    let e = PoseSolver::new(
        &cal,
        std::path::Path::new("x.yaml"),
        &names[2..],
        BeaconGeometry {
            sphere_offset_mm: 25.0,
            ..BeaconGeometry::default()
        },
        Gates::default(),
    )
    .unwrap_err();
    assert!(
        e.to_string().contains("cam7") && e.to_string().contains("x.yaml"),
        "{e}"
    );
}

mod hidden;
