//! A sphere seen by one camera only (hidden behind another in the other):
//! recovered from the rigid beacon on the pixels, the two fits told apart
//! by where the other camera could not see it. The poses were found by
//! sampling random beacon poses in the arm's reach.

use super::*;

/// The solver of the two default cameras with spheres of `radius_mm`.
fn solver_with_radius(radius_mm: f64) -> PoseSolver {
    let mut s = solver(2);
    s.beacon.sphere_radius_mm = radius_mm;
    s
}

/// The pose of `truth` with sphere `key` dropped from camera `cam`.
fn solve_without(solver: &PoseSolver, truth: &Spheres, cam: &str, keys: &[&str]) -> BeaconPose {
    let mut set = frames(truth, 2, 1);
    blobs_of(&mut set, cam).retain(|b| !keys.contains(&b.color.as_str()));
    solver.solve(&set, 0)
}

fn assert_true_pose(pose: &BeaconPose, truth: &Spheres) {
    assert!(pose.valid, "{:?}", pose.reason);
    assert_eq!(pose.reason, None);
    let got = [
        pose.spheres_mm.green,
        pose.spheres_mm.red,
        pose.spheres_mm.blue,
    ];
    let want = [truth.green, truth.red, truth.blue];
    for (g, w) in got.iter().zip(want) {
        assert!(paul_common::geometry::distance_mm(*g, w) < 1.0, "{pose:?}");
    }
    let q = quat_from_wxyz(pose.quaternion_wxyz);
    let angle = angle_between_deg(&q, &beacon_orientation(truth).unwrap());
    assert!(angle < 1.0, "{angle} deg: {pose:?}");
    assert!(pose.reprojection_px < 0.1, "{pose:?}");
}

#[test]
fn a_sphere_hidden_behind_another_in_one_camera_is_recovered() {
    // Green behind another sphere in cam1, then in cam0.
    for (green, euler, cam, key) in [
        (
            [-11.67, -104.2, -268.78],
            [74.38, -2.01, 9.27],
            "cam1",
            "green",
        ),
        (
            [134.14, -110.03, -348.45],
            [-7.09, -12.32, -58.36],
            "cam0",
            "green",
        ),
    ] {
        let truth = beacon(green, euler);
        let pose = solve_without(&solver(2), &truth, cam, &[key]);
        assert_true_pose(&pose, &truth);
    }
}

#[test]
fn the_fit_that_would_show_the_sphere_to_the_other_camera_is_rejected() {
    // Blue mostly behind red in cam1. cam0's pixel of it fits two poses; in
    // one of them cam1 would see blue well clear of red and green.
    let truth = beacon([-134.72, 51.32, -330.78], [88.69, -38.78, 47.41]);
    let pose = solve_without(&solver(2), &truth, "cam1", &["blue"]);
    assert_true_pose(&pose, &truth);
    // Spheres so large that both fits hide blue: the two fits remain.
    let pose = solve_without(&solver_with_radius(200.0), &truth, "cam1", &["blue"]);
    assert!(!pose.valid);
    assert!(pose.reason.unwrap().contains("ambiguous"));
}

#[test]
fn two_fits_that_both_hide_the_sphere_stay_invalid_as_ambiguous() {
    let truth = beacon([19.12, -131.67, -324.8], [12.68, 59.14, 32.55]);
    let pose = solve_without(&solver(2), &truth, "cam1", &["green"]);
    assert!(!pose.valid);
    assert_eq!(
        pose.reason.as_deref(),
        Some("green: seen by cam0 only, two poses fit (ambiguous)")
    );
}

#[test]
fn a_sphere_in_plain_view_yet_not_detected_stays_invalid() {
    // Red clear of the others in cam0 but missing there: no pose explains it.
    let truth = beacon([20.0, 10.0, -380.0], [10.0, 0.0, 0.0]);
    let pose = solve_without(&solver(2), &truth, "cam0", &["red"]);
    assert!(!pose.valid);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("red: seen by cam1 only (not detected by cam0)")
            && why.contains("show it to cam0"),
        "{why}"
    );
}

#[test]
fn two_spheres_seen_by_one_camera_stay_invalid() {
    let truth = beacon([-11.67, -104.2, -268.78], [74.38, -2.01, 9.27]);
    let pose = solve_without(&solver(2), &truth, "cam1", &["red", "blue"]);
    assert!(!pose.valid);
    let why = pose.reason.unwrap();
    assert!(
        why.contains("red: seen by cam0 only") && why.contains("blue: seen by cam0 only"),
        "{why}"
    );
}

#[test]
fn the_default_sphere_radius_is_the_simulators() {
    assert_eq!(
        BeaconGeometry::default().sphere_radius_mm,
        paul_twin::render::SPHERE_RADIUS_MM
    );
}
