//! A calibration that no longer fits, as separate processes on the
//! simulated rig (sim, gateway, two cameras, triangulator): the rig file's
//! calibration has cam1 tilted by 0.3° about its own centre, as a camera
//! bumped after its calibration. The triangulator's model fit cannot
//! explain the images: the poses are invalid, saying a camera moved since
//! its calibration and naming it, instead of shifted poses reported valid.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeMap;
use std::time::Duration;

use paul_common::calibration::Calibration;
use paul_common::msg::BeaconPose;
use paul_integration::*;

#[test]
fn a_camera_moved_since_its_calibration_is_named_not_measured_wrong() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    // cam1 tilted by 0.3° about its own horizontal axis (the image moves
    // 7 px up or down): R' = Q R, t' = Q t keeps its centre where it was.
    let shipped = root().join("deploy/calibration-sim.yaml");
    let mut cal = Calibration::load(&shipped).unwrap();
    let cam1 = cal.cameras.iter_mut().find(|c| c.name == "cam1").unwrap();
    let e = cam1.extrinsics.as_mut().unwrap();
    let (sin, cos) = 0.3f64.to_radians().sin_cos();
    let q = [[1.0, 0.0, 0.0], [0.0, cos, -sin], [0.0, sin, cos]];
    let r = e.rotation;
    e.rotation =
        std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| q[i][k] * r[k][j]).sum()));
    let t = e.translation_mm;
    e.translation_mm = std::array::from_fn(|i| (0..3).map(|k| q[i][k] * t[k]).sum());
    let moved = d.join("calibration-moved.yaml");
    cal.save(&moved).unwrap();
    let text = std::fs::read_to_string(&cfg).unwrap();
    let text = text.replace(
        &format!("file = {:?}", shipped.display().to_string()),
        &format!("file = {:?}", moved.display().to_string()),
    );
    assert!(text.contains("calibration-moved.yaml"), "{text}");
    std::fs::write(&cfg, text).unwrap();

    let _sim = start_service(&cfg, "sim", d);
    let _valves = start_service(&cfg, "valves", d);
    let _cameras = spawn_cameras(&cfg, d);
    let _tri = start_service(&cfg, "triangulator", d);
    // The gateway lights the beacon once the bench is up: the poses before
    // (no sphere seen) are left out; 120 after them.
    let dark = |p: &BeaconPose| {
        p.reason
            .as_deref()
            .is_some_and(|r| r.contains("seen by no camera"))
    };
    let poses: Vec<BeaconPose> = beacon_poses(&cfg, Duration::from_secs(90), |p| {
        p.iter().skip_while(|p| dark(p)).count() >= 120
    })
    .into_iter()
    .skip_while(|p| dark(p))
    .collect();
    let logs = service_logs(d, &["sim", "valves", "triangulator"]);
    assert!(poses.len() >= 100, "{} poses\n{logs}", poses.len());
    let mut why: BTreeMap<String, usize> = BTreeMap::new();
    for p in poses.iter().filter(|p| !p.valid) {
        let r = p.reason.clone().unwrap_or_default();
        let kind = r.split(" by ").next().unwrap_or_default().to_string();
        *why.entry(kind).or_default() += 1;
    }
    let valid = poses.iter().filter(|p| p.valid).count();
    println!(
        "FIGURES cam1 tilted 0.3°: {valid} of {} poses valid; invalid by reason: {why:?}",
        poses.len()
    );
    assert!(
        valid * 20 <= poses.len(),
        "{valid} of {} valid: {why:?}",
        poses.len()
    );
    // Of the poses both cameras had a frame for (a loaded machine drops
    // some), nearly all say a camera moved and name one. With two cameras
    // the fit shares the misfit between them, so either may be named.
    let framed: Vec<&BeaconPose> = poses
        .iter()
        .filter(|p| {
            !p.reason
                .as_deref()
                .is_some_and(|r| r.contains("no frame at this stamp"))
        })
        .collect();
    assert!(framed.len() >= 60, "{} framed: {why:?}", framed.len());
    let named = framed.iter().filter(|p| {
        p.reason.as_deref().is_some_and(|r| {
            r.contains("the camera moved since its calibration")
                && (r.contains("cam1:") || r.contains("cam0:"))
        })
    });
    assert!(named.count() * 10 >= framed.len() * 9, "{why:?}");
    println!("for example: {:?}", framed[0].reason);
}
