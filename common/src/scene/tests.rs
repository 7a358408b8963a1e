//! Tests of the scene builder: units, the arm's source, the calibration
//! reader and the encoding.

use super::*;
use crate::msg::{Blob, SegmentTruth};

fn keys() -> Keys {
    Keys::new("paul")
}

fn truth(stamp_ns: u64, segments: Vec<SegmentTruth>) -> SimTruth {
    SimTruth {
        stamp_ns,
        sim_time_s: 1.0,
        fills_ms: vec![0.0; 9],
        position_mm: [1.0, 2.0, -390.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        spheres_mm: Spheres {
            green: [1.0, 2.0, -390.0],
            red: [26.0, 2.0, -390.0],
            blue: [1.0, 27.0, -390.0],
        },
        payload_g: 0.0,
        punctured: Vec::new(),
        led_rgb: [255, 255, 255],
        occluded: Vec::new(),
        segments,
        board: None,
    }
}

fn pose(stamp_ns: u64) -> BeaconPose {
    BeaconPose {
        stamp_ns,
        seq: 1,
        valid: true,
        reason: None,
        position_mm: [10.0, 0.0, -380.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        euler_zyx_deg: [0.0, 0.0, 0.0],
        spheres_mm: Spheres {
            green: [10.0, 0.0, -380.0],
            red: [35.0, 0.0, -380.0],
            blue: [10.0, 25.0, -380.0],
        },
        reprojection_px: 0.2,
    }
}

fn scene_of(out: &[SceneOutput]) -> &SceneUpdate {
    out.iter()
        .find_map(|o| match &o.message {
            SceneMessage::Scene(s) => Some(s),
            _ => None,
        })
        .expect("a scene")
}

fn source(scene: &SceneUpdate) -> &str {
    &scene.entities[0].metadata[0].value
}

#[test]
fn spheres_are_drawn_in_metres_in_the_rig_frame() {
    let mut b = SceneBuilder::new(&keys(), RigGeometry::default(), Vec::new());
    let out = b.on_truth(&truth(5_000_000_001, Vec::new()));
    assert_eq!(out[0].topic, "paul/viz/scene");
    let scene = scene_of(&out);
    let beacon = &scene.entities[0];
    assert_eq!(beacon.id, "beacon");
    assert_eq!(beacon.frame_id, "rig");
    assert_eq!(beacon.timestamp, Some(Timestamp::new(5, 1)));
    let red = beacon.spheres[1].pose.unwrap().position.unwrap();
    assert!((red.x - 0.026).abs() < 1e-12 && (red.z + 0.39).abs() < 1e-12);
    assert_eq!(beacon.spheres[1].color, Some(sphere_color("red")));
    assert_eq!(source(scene), "truth");
    let ids: Vec<_> = scene.entities.iter().map(|e| e.id.as_str()).collect();
    assert_eq!(ids, ["beacon", "arm", "cube"]);
}

#[test]
fn a_straight_arm_hangs_down_to_the_beacon() {
    let seg = SegmentTruth {
        curvature_per_mm: 0.0,
        bend_azimuth_deg: 0.0,
        bend_deg: 0.0,
        length_mm: 100.0,
    };
    let pts = backbone_mm(&truth(1, vec![seg; 3]), &RigGeometry::default());
    // Three segments and connectors: 360 mm straight down, then the beacon.
    let end = pts[pts.len() - 2];
    assert!(end[0].abs() < 1e-9 && end[1].abs() < 1e-9 && (end[2] + 360.0).abs() < 1e-9);
    assert_eq!(*pts.last().unwrap(), [1.0, 2.0, -390.0]);
}

#[test]
fn a_bent_segment_bends_toward_its_azimuth() {
    let seg = SegmentTruth {
        curvature_per_mm: std::f64::consts::FRAC_PI_2 / 100.0,
        bend_azimuth_deg: 90.0,
        bend_deg: 90.0,
        length_mm: 100.0,
    };
    let pts = backbone_mm(&truth(1, vec![seg]), &RigGeometry::default());
    // A quarter circle of radius 100/(pi/2) toward +y, then a connector along +y.
    let r = 100.0 / std::f64::consts::FRAC_PI_2;
    let end = pts[pts.len() - 2];
    assert!(end[0].abs() < 1e-9, "{end:?}");
    assert!((end[1] - (r + 20.0)).abs() < 1e-9, "{end:?}");
    assert!((end[2] + r).abs() < 1e-9, "{end:?}");
}

#[test]
fn the_measured_pose_draws_the_arm_only_without_a_fresh_truth() {
    let mut b = SceneBuilder::new(&keys(), RigGeometry::default(), Vec::new());
    let out = b.on_pose(&pose(1_000));
    assert_eq!(out[0].topic, "paul/viz/pose");
    match &out[0].message {
        SceneMessage::Pose(p) => {
            let pos = p.pose.unwrap().position.unwrap();
            assert!((pos.x - 0.01).abs() < 1e-12 && (pos.z + 0.38).abs() < 1e-12);
            assert_eq!(p.frame_id, "rig");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(source(scene_of(&out)), "measured");
    b.on_truth(&truth(2_000, Vec::new()));
    let out = b.on_pose(&pose(3_000));
    assert_eq!(out.len(), 1, "the truth draws the scene");
    let out = b.on_pose(&pose(2_000 + TRUTH_STALE_NS));
    assert_eq!(source(scene_of(&out)), "measured", "the truth went quiet");
    let mut invalid = pose(5);
    invalid.valid = false;
    assert!(b.on_pose(&invalid).is_empty());
}

#[test]
fn blobs_become_circles_on_their_camera() {
    let b = SceneBuilder::new(&keys(), RigGeometry::default(), Vec::new());
    let blobs = CameraBlobs {
        cam: "cam1".into(),
        seq: 3,
        stamp_ns: 42,
        blobs: vec![Blob {
            color: "blue".into(),
            u: 100.5,
            v: 200.25,
            radius_px: 7.0,
            score: 0.9,
        }],
        parts: Vec::new(),
    };
    let out = b.on_blobs(&blobs);
    assert_eq!(out.topic, "paul/camera/cam1/annotations");
    let SceneMessage::Annotations(a) = out.message else {
        panic!("annotations")
    };
    assert_eq!(
        a.circles[0].position,
        Some(Point2 {
            x: 100.5,
            y: 200.25
        })
    );
    assert_eq!(a.circles[0].diameter, 14.0);
    assert_eq!(a.circles[0].outline_color, Some(sphere_color("blue")));
    assert_eq!(a.texts[0].text, "blue 0.90");
}

#[test]
fn the_rig_calibration_places_the_cameras_where_it_says() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/calibration-sim.yaml");
    let cams = read_calibration(&path).unwrap();
    let names: Vec<_> = cams.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["cam0", "cam1"]);
    assert_eq!((cams[0].width, cams[0].height), (1920, 1080));
    assert_eq!(cams[0].distortion.len(), 5);
    // The file also holds each camera's centre: the transform must agree.
    let text = std::fs::read_to_string(&path).unwrap();
    let centres: Vec<Vec3> = text
        .split("position_mm:")
        .skip(1)
        .map(|chunk| {
            let data = chunk.split('[').nth(1).unwrap().split(']').next().unwrap();
            let v: Vec<f64> = data.split(',').map(|n| n.trim().parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    let b = SceneBuilder::new(&keys(), RigGeometry::default(), cams);
    let out = b.transforms(7);
    assert_eq!(out[0].topic, "paul/viz/transforms");
    let SceneMessage::Transforms(t) = &out[0].message else {
        panic!("transforms")
    };
    for (tf, centre) in t.transforms.iter().zip(&centres) {
        assert_eq!(tf.parent_frame_id, "rig");
        let p = tf.translation.unwrap();
        for (got, want) in [p.x, p.y, p.z].iter().zip(centre) {
            assert!((got * 1000.0 - want).abs() < 1e-6, "{got} vs {want}");
        }
    }
    assert_eq!(out[1].topic, "paul/camera/cam0/calibration");
}

#[test]
fn a_file_without_cameras_or_with_a_bad_one_is_an_error_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.yaml");
    std::fs::write(&path, "%YAML:1.0\n---\nrig: x\n").unwrap();
    let e = read_calibration(&path).unwrap_err();
    assert!(e.to_string().contains("field `cameras`"), "{e}");
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/calibration-sim.yaml");
    let text = std::fs::read_to_string(shipped).unwrap();
    std::fs::write(
        &path,
        text.replacen("image_width: 1920", "image_width: 19x0", 1),
    )
    .unwrap();
    let e = read_calibration(&path).unwrap_err();
    assert!(e.to_string().contains("(cam0).image_width"), "{e}");
    assert!(matches!(
        read_calibration(Path::new("/nonexistent/calib.yaml")),
        Err(CalibError::Missing { .. })
    ));
}

#[test]
fn transforms_repeat_once_a_period() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/calibration-sim.yaml");
    let cams = read_calibration(&path).unwrap();
    let mut b = SceneBuilder::new(&keys(), RigGeometry::default(), cams);
    let count = |out: &[SceneOutput]| {
        out.iter()
            .filter(|o| matches!(o.message, SceneMessage::Transforms(_)))
            .count()
    };
    assert_eq!(count(&b.on_truth(&truth(1_000, Vec::new()))), 1);
    assert_eq!(count(&b.on_truth(&truth(2_000, Vec::new()))), 0);
    assert_eq!(
        count(&b.on_truth(&truth(1_000 + TRANSFORMS_PERIOD_NS, Vec::new()))),
        1
    );
}

#[test]
fn messages_encode_with_foxglove_schema_names() {
    let mut b = SceneBuilder::new(&keys(), RigGeometry::default(), Vec::new());
    let scene = b.on_truth(&truth(1, Vec::new())).remove(0);
    let e = encode(&scene.message).unwrap();
    assert_eq!(e.schema_name, "foxglove.SceneUpdate");
    assert_eq!(e.schema_encoding, "protobuf");
    assert_eq!(e.message_encoding, "protobuf");
    assert!(!e.data.is_empty() && !e.schema_data.is_empty());
    let pose = b.on_pose(&pose(2)).remove(0);
    assert_eq!(
        encode(&pose.message).unwrap().schema_name,
        "foxglove.PoseInFrame"
    );
}
