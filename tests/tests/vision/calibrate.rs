//! `paulctl calibrate` end to end on the simulated rig: the simulator, both
//! camera processes, the triangulator (which reads the cameras' JPEG images
//! and makes the estimates), and the command placing the board through
//! `<ns>/sim/control` and asking the triangulator what it sees. The file it writes is checked against the virtual cameras the
//! simulator renders with (the test may look; the command may not).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Command, Output};
use std::time::Duration;

use paul_integration::*;
use paul_twin::render::default_camera;

fn paulctl(cfg: &Path, args: &[&str]) -> Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .arg("calibrate")
            .arg("--config")
            .arg(cfg)
            .args(args),
        Duration::from_secs(180),
    )
}

#[test]
fn calibrate_intrinsics_and_extrinsics_from_the_cameras_images() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    let file = d.join("calibration.yaml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("file = ") {
                format!("file = {:?}", file.display().to_string())
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&cfg, text).unwrap();
    let _sim = spawn_service(&cfg, &["paul-sim"], &d.join("sim.log"));
    let _cameras = spawn_cameras(&cfg, d);
    let _tri = spawn_service(&cfg, &["paul-triangulator"], &d.join("tri.log"));

    // Extrinsics need the lenses first: said, with the command to run.
    let early = paulctl(&cfg, &["extrinsics"]);
    assert!(!early.status.success());
    let err = String::from_utf8_lossy(&early.stderr);
    assert!(err.contains("calibrate intrinsics"), "{err}");

    for cam in ["cam0", "cam1"] {
        let out = paulctl(&cfg, &["intrinsics", "--camera", cam, "--views", "10"]);
        let text = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(out.status.success(), "{out:?}");
        println!("{text}");
        assert!(text.contains("RMS reprojection error"), "{text}");
    }
    let out = paulctl(&cfg, &["extrinsics"]);
    assert!(out.status.success(), "{out:?}");
    println!("{}", String::from_utf8_lossy(&out.stdout));

    let cal = paul_common::calibration::Calibration::load(&file).unwrap();
    for (i, name) in ["cam0", "cam1"].into_iter().enumerate() {
        let c = cal.camera(name).unwrap();
        let truth = default_camera(i).unwrap();
        assert!(c.rms_px < 0.5, "{name}: RMS {} px", c.rms_px);
        let fx = c.camera_matrix[0][0];
        assert!(
            (fx - truth.intrinsics.fx).abs() < 0.01 * truth.intrinsics.fx,
            "{name}: fx {fx} vs {}",
            truth.intrinsics.fx
        );
        let e = c.extrinsics.as_ref().expect("extrinsics written");
        let off = paul_common::geometry::distance_mm(e.position_mm(), truth.centre());
        println!("FIGURES {name}: intrinsic RMS {:.3} px, fx off by {:.2} px, centre {off:.1} mm from the simulator's", c.rms_px, fx - truth.intrinsics.fx);
        assert!(off < 10.0, "{name}: centre {off:.1} mm off");
    }
}
