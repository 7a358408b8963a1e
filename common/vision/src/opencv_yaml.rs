//! The calibration file against OpenCV itself: `cv::FileStorage` reads what
//! `paul_common::calibration` writes, and that reads what `FileStorage`
//! writes, number for number.

use opencv::core::{FileNodeTraitConst, MatTraitConst};
use opencv::core::{FileStorage, FileStorageTrait, FileStorageTraitConst, FileStorage_Mode, Mat};
use paul_common::calibration::Calibration;

/// The shipped calibration of the simulated rig, the second camera without
/// its extrinsics (as before `paulctl calibrate extrinsics` has run).
pub(crate) fn sample() -> Calibration {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/calibration-sim.yaml");
    let mut cal = Calibration::load(&path).unwrap();
    cal.cameras[1].extrinsics = None;
    cal
}

fn mat_rows(m: &Mat) -> Vec<Vec<f64>> {
    (0..m.rows())
        .map(|i| {
            (0..m.cols())
                .map(|j| *m.at_2d::<f64>(i, j).unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn opencv_reads_what_we_write() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("calibration.yaml");
    let cal = sample();
    cal.save(&path).unwrap();
    let fs = FileStorage::new(path.to_str().unwrap(), FileStorage_Mode::READ as i32, "").unwrap();
    assert!(fs.is_opened().unwrap());
    let root = fs.root(0).unwrap();
    assert_eq!(root.get("rig").unwrap().to_string().unwrap(), "sim-paul");
    let cams = root.get("cameras").unwrap();
    assert_eq!(cams.size().unwrap(), 2);
    for (i, want) in cal.cameras.iter().enumerate() {
        let c = cams.at(i as i32).unwrap();
        assert_eq!(c.get("name").unwrap().to_string().unwrap(), want.name);
        assert_eq!(
            c.get("image_width").unwrap().to_i32().unwrap() as u32,
            want.image_width
        );
        let k = c.get("camera_matrix").unwrap().mat().unwrap();
        let k_want: Vec<Vec<f64>> = want.camera_matrix.iter().map(|r| r.to_vec()).collect();
        assert_eq!(mat_rows(&k), k_want);
        let d = c.get("distortion_coefficients").unwrap().mat().unwrap();
        assert_eq!(mat_rows(&d), vec![want.distortion.clone()]);
        assert_eq!(c.get("rms_px").unwrap().to_f64().unwrap(), want.rms_px);
        assert_eq!(c.get("date").unwrap().to_string().unwrap(), want.date);
        let r = c.get("rotation").unwrap();
        match &want.extrinsics {
            Some(e) => {
                let got = mat_rows(&r.mat().unwrap());
                assert_eq!(
                    got,
                    e.rotation.iter().map(|r| r.to_vec()).collect::<Vec<_>>()
                );
                let t = mat_rows(&c.get("translation_mm").unwrap().mat().unwrap());
                assert_eq!(
                    t,
                    e.translation_mm
                        .iter()
                        .map(|v| vec![*v])
                        .collect::<Vec<_>>()
                );
            }
            None => assert!(r.is_none().unwrap()),
        }
    }
}

#[test]
fn we_read_what_opencv_writes() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("calibration.yaml");
    let cal = sample();
    let name = path.to_str().unwrap();
    let mut fs = FileStorage::new(name, FileStorage_Mode::WRITE as i32, "").unwrap();
    fs.write_str("rig", &cal.rig).unwrap();
    fs.start_write_struct("cameras", opencv::core::FileNode_SEQ, "")
        .unwrap();
    for c in &cal.cameras {
        fs.start_write_struct("", opencv::core::FileNode_MAP, "")
            .unwrap();
        fs.write_str("name", &c.name).unwrap();
        fs.write_i32("image_width", c.image_width as i32).unwrap();
        fs.write_i32("image_height", c.image_height as i32).unwrap();
        fs.write_mat(
            "camera_matrix",
            &Mat::from_slice_2d(&c.camera_matrix).unwrap(),
        )
        .unwrap();
        let d = Mat::from_slice_2d(&[c.distortion.as_slice()]).unwrap();
        fs.write_mat("distortion_coefficients", &d).unwrap();
        fs.write_f64("rms_px", c.rms_px).unwrap();
        fs.write_i32("views", c.views as i32).unwrap();
        fs.write_str("date", &c.date).unwrap();
        if let Some(e) = &c.extrinsics {
            fs.write_mat("rotation", &Mat::from_slice_2d(&e.rotation).unwrap())
                .unwrap();
            let t = e.translation_mm;
            let col = Mat::from_slice_2d(&[[t[0]], [t[1]], [t[2]]]).unwrap();
            fs.write_mat("translation_mm", &col).unwrap();
            fs.write_f64("extrinsics_rms_px", e.rms_px).unwrap();
            fs.write_str("extrinsics_date", &e.date).unwrap();
        }
        fs.end_write_struct().unwrap();
    }
    fs.end_write_struct().unwrap();
    fs.release().unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("%YAML:1.0"), "{text}");
    assert_eq!(Calibration::load(&path).unwrap(), cal, "{text}");
}
