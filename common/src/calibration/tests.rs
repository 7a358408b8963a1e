//! Calibration file round trips and the errors for missing, corrupt and
//! malformed files.

use super::*;

pub(crate) fn sample() -> Calibration {
    Calibration {
        rig: "sim-paul".into(),
        cameras: vec![
            CameraCalibration {
                name: "cam0".into(),
                image_width: 1920,
                image_height: 1080,
                camera_matrix: [[1400.1, 0.0, 961.3], [0.0, 1401.5, 538.2], [0.0, 0.0, 1.0]],
                distortion: vec![-0.12, 0.09, 0.0008, -0.0005, -0.02],
                rms_px: 0.125,
                views: 20,
                date: "2025-01-31T10:00:00Z".into(),
                extrinsics: Some(Extrinsics {
                    rotation: [[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]],
                    translation_mm: [10.5, -220.0, 950.25],
                    rms_px: 0.08,
                    date: "2025-01-31T11:00:00Z".into(),
                }),
            },
            CameraCalibration {
                name: "cam1".into(),
                image_width: 1280,
                image_height: 720,
                camera_matrix: [[900.0, 0.0, 640.0], [0.0, 900.0, 360.0], [0.0, 0.0, 1.0]],
                distortion: vec![0.0; 5],
                rms_px: 0.3,
                views: 12,
                date: String::new(),
                extrinsics: None,
            },
        ],
    }
}

#[test]
fn round_trips_through_its_yaml() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/calibration.yaml");
    let cal = sample();
    cal.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("%YAML:1.0"), "{text}");
    assert!(text.contains("!!opencv-matrix"), "{text}");
    assert!(text.contains("position_mm"), "{text}");
    assert_eq!(Calibration::load(&path).unwrap(), cal);
}

#[test]
fn the_camera_centre_is_minus_r_transpose_t() {
    let e = sample().cameras[0].extrinsics.clone().unwrap();
    let c = Vector3::from(e.position_mm());
    assert!((e.r() * c + e.t()).norm() < 1e-9);
}

#[test]
fn a_missing_file_names_the_file() {
    let e = Calibration::load(Path::new("/nonexistent/cal.yaml")).unwrap_err();
    assert!(matches!(e, CalibError::Missing { .. }));
    assert!(e.to_string().contains("/nonexistent/cal.yaml"), "{e}");
}

fn load_text(text: &str) -> Result<Calibration, CalibError> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.yaml");
    std::fs::write(&path, text).unwrap();
    Calibration::load(&path)
}

fn field_of(e: &CalibError) -> &str {
    match e {
        CalibError::Field { field, .. } => field,
        other => panic!("expected a field error, got {other}"),
    }
}

#[test]
fn a_corrupt_file_is_unreadable_and_named() {
    let e = load_text("%YAML:1.0\n---\ncameras: [ {name: cam0, \n").unwrap_err();
    assert!(matches!(e, CalibError::Unreadable { .. }), "{e}");
    assert!(e.to_string().contains("c.yaml"), "{e}");
}

const GOOD_K: &str = "!!opencv-matrix\n         rows: 3\n         cols: 3\n         dt: d\n         data: [ 1400., 0., 960., 0., 1400., 540., 0., 0., 1. ]";
const GOOD_D: &str = "!!opencv-matrix\n         rows: 1\n         cols: 5\n         dt: d\n         data: [ 0., 0., 0., 0., 0. ]";

fn one_camera(k: &str, d: &str, extra: &str) -> String {
    format!(
        "%YAML:1.0\n---\ncameras:\n   -\n      name: cam0\n      image_width: 1920\n      image_height: 1080\n      camera_matrix: {k}\n      distortion_coefficients: {d}\n      rms_px: 0.1\n      views: 10\n{extra}"
    )
}

#[test]
fn a_minimal_hand_written_file_loads() {
    let cal = load_text(&one_camera(GOOD_K, GOOD_D, "")).unwrap();
    assert_eq!(cal.cameras.len(), 1);
    assert!(cal.cameras[0].extrinsics.is_none());
}

#[test]
fn bad_fields_are_named() {
    let no_cameras = load_text("%YAML:1.0\n---\nrig: x\n").unwrap_err();
    assert_eq!(field_of(&no_cameras), "cameras");

    let bad_k = GOOD_K
        .replace("rows: 3", "rows: 1")
        .replace("cols: 3", "cols: 9");
    let e = load_text(&one_camera(&bad_k, GOOD_D, "")).unwrap_err();
    assert_eq!(field_of(&e), "cameras[0] (cam0).camera_matrix", "{e}");
    assert!(e.to_string().contains("3x3"), "{e}");

    let e = load_text(&one_camera(GOOD_K, "[ 1, 2 ]", "")).unwrap_err();
    assert_eq!(
        field_of(&e),
        "cameras[0] (cam0).distortion_coefficients",
        "{e}"
    );

    let e =
        load_text(&one_camera(GOOD_K, GOOD_D, "").replace("      views: 10\n", "")).unwrap_err();
    assert_eq!(field_of(&e), "cameras[0] (cam0).views", "{e}");

    let not_a_rotation = "      rotation: !!opencv-matrix\n         rows: 3\n         cols: 3\n         dt: d\n         data: [ 2., 0., 0., 0., 1., 0., 0., 0., 1. ]\n";
    let e = load_text(&one_camera(GOOD_K, GOOD_D, not_a_rotation)).unwrap_err();
    assert_eq!(field_of(&e), "cameras[0] (cam0).rotation", "{e}");

    let e =
        load_text(&one_camera(GOOD_K, GOOD_D, "").replace("name: cam0", "nme: cam0")).unwrap_err();
    assert_eq!(field_of(&e), "cameras[0].name", "{e}");
}

#[test]
fn the_flow_style_of_the_layout_comment_loads_too() {
    let k = "{ rows: 3, cols: 3, dt: d, data: [ 1400., 0., 960., 0., 1400., 540., 0., 0., 1. ] }";
    let cal = load_text(&one_camera(k, GOOD_D, "")).unwrap();
    assert_eq!(cal.cameras[0].camera_matrix[0], [1400.0, 0.0, 960.0]);
}

#[test]
fn numbers_that_are_not_numbers_are_named_not_zeroed() {
    let e = load_text(
        &one_camera(GOOD_K, GOOD_D, "").replace("image_width: 1920", "image_width: wide"),
    )
    .unwrap_err();
    assert_eq!(field_of(&e), "cameras[0] (cam0).image_width", "{e}");
    let e = load_text(&one_camera(
        &GOOD_K.replace("1400., 0., 960.", "1400., x, 960."),
        GOOD_D,
        "",
    ))
    .unwrap_err();
    assert_eq!(field_of(&e), "cameras[0] (cam0).camera_matrix", "{e}");
    assert!(e.to_string().contains("other than numbers"), "{e}");
}

#[test]
fn numbers_are_written_so_they_read_back_exactly() {
    let mut cal = sample();
    cal.cameras[0].distortion = vec![1e-5, -2.5e-12, 0.1 + 0.2, 1e300, 0.0];
    let text = cal.to_yaml();
    assert!(text.contains("1.0e-5"), "{text}");
    let back = Calibration::parse(&text, Path::new("x.yaml")).unwrap();
    assert_eq!(back, cal);
}

#[test]
fn an_empty_camera_list_is_written_as_one() {
    let cal = Calibration {
        rig: "r".into(),
        cameras: Vec::new(),
    };
    let text = cal.to_yaml();
    assert!(text.contains("cameras: []"), "{text}");
    assert_eq!(Calibration::parse(&text, Path::new("x.yaml")).unwrap(), cal);
}
