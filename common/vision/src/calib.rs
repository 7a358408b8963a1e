//! The rig's calibration file: OpenCV's YAML (`cv::FileStorage`), one file
//! per rig, named by `[calibration] file` of the rig file (relative to it).
//!
//! Layout (every length in mm, pixels for the image):
//!
//! ```yaml
//! %YAML:1.0
//! ---
//! rig: "sim-paul"
//! cameras:
//!    - name: cam0
//!      image_width: 1920
//!      image_height: 1080
//!      camera_matrix: !!opencv-matrix { rows: 3, cols: 3, dt: d, data: [...] }
//!      distortion_coefficients: !!opencv-matrix { rows: 1, cols: 5, ... }  # k1 k2 p1 p2 k3
//!      rms_px: 0.12             # calibrateCamera's RMS reprojection error
//!      views: 20                # board views the intrinsics came from
//!      date: "2025-01-31T10:00:00Z"
//!      # present once `paulctl calibrate extrinsics` has run:
//!      rotation: !!opencv-matrix { rows: 3, cols: 3, ... }   # rig -> camera, X_c = R X_rig + t
//!      translation_mm: !!opencv-matrix { rows: 3, cols: 1, ... }
//!      position_mm: !!opencv-matrix { rows: 3, cols: 1, ... } # the camera centre in the rig frame (-R^T t), for people
//!      extrinsics_rms_px: 0.09
//!      extrinsics_date: "..."
//! ```
//!
//! The rig frame is DESIGN §11's: origin at the centre of the arm's base,
//! z up. A missing or corrupt file, or a field that is absent or of the wrong
//! shape, is an error naming the file and the field.

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use opencv::core::{FileNode, FileNodeTraitConst, FileStorage, FileStorageTraitConst, Mat};
use opencv::core::{FileStorageTrait, FileStorage_Mode, MatTraitConst, CV_64F};

/// What went wrong with a calibration file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibError {
    #[error("calibration file {file} does not exist: run `paulctl calibrate intrinsics --camera <cam>` then `paulctl calibrate extrinsics`")]
    Missing { file: PathBuf },
    #[error("calibration file {file}: cannot read it: {detail}")]
    Unreadable { file: PathBuf, detail: String },
    #[error("calibration file {file}: field `{field}`: {detail}")]
    Field {
        file: PathBuf,
        field: String,
        detail: String,
    },
    #[error("calibration file {file}: cannot write it: {detail}")]
    Write { file: PathBuf, detail: String },
}

/// Where a camera is in the rig frame (OpenCV's convention:
/// `X_camera = rotation * X_rig + translation_mm`).
#[derive(Debug, Clone, PartialEq)]
pub struct Extrinsics {
    pub rotation: [[f64; 3]; 3],
    pub translation_mm: [f64; 3],
    /// RMS reprojection error of the board view the pose came from, px.
    pub rms_px: f64,
    pub date: String,
}

impl Extrinsics {
    pub fn r(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::from_fn(|i, j| r[i][j])
    }

    pub fn t(&self) -> Vector3<f64> {
        Vector3::from(self.translation_mm)
    }

    /// The camera centre in the rig frame, mm (`−Rᵀ t`).
    pub fn position_mm(&self) -> [f64; 3] {
        (-(self.r().transpose() * self.t())).into()
    }
}

/// One camera's calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraCalibration {
    pub name: String,
    pub image_width: u32,
    pub image_height: u32,
    /// OpenCV's `K`, row-major.
    pub camera_matrix: [[f64; 3]; 3],
    /// OpenCV's `distCoeffs`: k1 k2 p1 p2 [k3 [k4 k5 k6]].
    pub distortion: Vec<f64>,
    /// RMS reprojection error of the intrinsic calibration, px.
    pub rms_px: f64,
    /// Board views the intrinsics came from.
    pub views: u32,
    pub date: String,
    /// Absent until the extrinsic calibration has run.
    pub extrinsics: Option<Extrinsics>,
}

impl CameraCalibration {
    pub fn k(&self) -> Matrix3<f64> {
        let k = &self.camera_matrix;
        Matrix3::from_fn(|i, j| k[i][j])
    }
}

/// The whole file: every camera of one rig.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Calibration {
    pub rig: String,
    pub cameras: Vec<CameraCalibration>,
}

impl Calibration {
    /// The camera called `name`.
    pub fn camera(&self, name: &str) -> Option<&CameraCalibration> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// Replaces (or adds) the camera of the same name.
    pub fn upsert(&mut self, cam: CameraCalibration) {
        match self.cameras.iter_mut().find(|c| c.name == cam.name) {
            Some(slot) => *slot = cam,
            None => self.cameras.push(cam),
        }
    }

    /// Reads `path`.
    pub fn load(path: &Path) -> Result<Calibration, CalibError> {
        if !path.exists() {
            return Err(CalibError::Missing {
                file: path.to_path_buf(),
            });
        }
        let unreadable = |detail: String| CalibError::Unreadable {
            file: path.to_path_buf(),
            detail,
        };
        let name = path
            .to_str()
            .ok_or_else(|| unreadable("the path is not UTF-8".into()))?;
        let fs = FileStorage::new(name, FileStorage_Mode::READ as i32, "")
            .map_err(|e| unreadable(e.message))?;
        if !fs.is_opened().map_err(|e| unreadable(e.message))? {
            return Err(unreadable("OpenCV cannot open it".into()));
        }
        let r = Reader { file: path };
        let root = fs.root(0).map_err(|e| unreadable(e.message))?;
        let rig = r.opt_string(&root, "rig", "rig")?.unwrap_or_default();
        let cams = r.node(&root, "cameras", "cameras")?;
        if !cams.is_seq().unwrap_or(false) {
            return Err(r.field("cameras", "expected a sequence of cameras"));
        }
        let n = cams.size().unwrap_or(0);
        let mut cameras = Vec::with_capacity(n);
        for i in 0..n {
            let node = cams
                .at(i as i32)
                .map_err(|e| r.field(&format!("cameras[{i}]"), &e.message))?;
            cameras.push(r.camera(&node, i)?);
        }
        Ok(Calibration { rig, cameras })
    }

    /// Writes `path` (creating its folder), replacing it atomically.
    pub fn save(&self, path: &Path) -> Result<(), CalibError> {
        let write = |detail: String| CalibError::Write {
            file: path.to_path_buf(),
            detail,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| write(e.to_string()))?;
        }
        let tmp = path.with_extension("yaml.tmp");
        let tmp_name = tmp
            .to_str()
            .ok_or_else(|| write("the path is not UTF-8".into()))?;
        self.write_to(tmp_name).map_err(|e| write(e.message))?;
        std::fs::rename(&tmp, path).map_err(|e| write(e.to_string()))
    }

    fn write_to(&self, name: &str) -> opencv::Result<()> {
        let mut fs = FileStorage::new(name, FileStorage_Mode::WRITE as i32, "")?;
        fs.write_str("rig", &self.rig)?;
        fs.start_write_struct("cameras", opencv::core::FileNode_SEQ, "")?;
        for c in &self.cameras {
            fs.start_write_struct("", opencv::core::FileNode_MAP, "")?;
            fs.write_str("name", &c.name)?;
            fs.write_i32("image_width", c.image_width as i32)?;
            fs.write_i32("image_height", c.image_height as i32)?;
            fs.write_mat("camera_matrix", &Mat::from_slice_2d(&c.camera_matrix)?)?;
            let d = Mat::from_slice_2d(&[c.distortion.as_slice()])?;
            fs.write_mat("distortion_coefficients", &d)?;
            fs.write_f64("rms_px", c.rms_px)?;
            fs.write_i32("views", c.views as i32)?;
            fs.write_str("date", &c.date)?;
            if let Some(e) = &c.extrinsics {
                fs.write_mat("rotation", &Mat::from_slice_2d(&e.rotation)?)?;
                let col = |v: [f64; 3]| Mat::from_slice_2d(&[[v[0]], [v[1]], [v[2]]]);
                fs.write_mat("translation_mm", &col(e.translation_mm)?)?;
                fs.write_mat("position_mm", &col(e.position_mm())?)?;
                fs.write_f64("extrinsics_rms_px", e.rms_px)?;
                fs.write_str("extrinsics_date", &e.date)?;
            }
            fs.end_write_struct()?;
        }
        fs.end_write_struct()?;
        fs.release()
    }
}

/// Reads fields of one file, with errors that name it and the field.
struct Reader<'a> {
    file: &'a Path,
}

impl Reader<'_> {
    fn field(&self, field: &str, detail: &str) -> CalibError {
        CalibError::Field {
            file: self.file.to_path_buf(),
            field: field.to_string(),
            detail: detail.to_string(),
        }
    }

    fn opt_node(
        &self,
        parent: &FileNode,
        key: &str,
        field: &str,
    ) -> Result<Option<FileNode>, CalibError> {
        let n = parent.get(key).map_err(|e| self.field(field, &e.message))?;
        Ok((!n.is_none().unwrap_or(true)).then_some(n))
    }

    fn node(&self, parent: &FileNode, key: &str, field: &str) -> Result<FileNode, CalibError> {
        self.opt_node(parent, key, field)?
            .ok_or_else(|| self.field(field, "missing"))
    }

    fn opt_string(
        &self,
        parent: &FileNode,
        key: &str,
        field: &str,
    ) -> Result<Option<String>, CalibError> {
        match self.opt_node(parent, key, field)? {
            None => Ok(None),
            Some(n) if n.is_string().unwrap_or(false) => n
                .to_string()
                .map(Some)
                .map_err(|e| self.field(field, &e.message)),
            Some(_) => Err(self.field(field, "expected a string")),
        }
    }

    fn number(&self, parent: &FileNode, key: &str, field: &str) -> Result<f64, CalibError> {
        let n = self.node(parent, key, field)?;
        if !(n.is_real().unwrap_or(false) || n.is_int().unwrap_or(false)) {
            return Err(self.field(field, "expected a number"));
        }
        let v = n.to_f64().map_err(|e| self.field(field, &e.message))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.field(field, "expected a finite number"))
        }
    }

    fn count(
        &self,
        parent: &FileNode,
        key: &str,
        field: &str,
        min: f64,
    ) -> Result<u32, CalibError> {
        let v = self.number(parent, key, field)?;
        if v.fract() == 0.0 && v >= min && v <= u32::MAX as f64 {
            Ok(v as u32)
        } else {
            Err(self.field(field, &format!("expected a whole number ≥ {min}, got {v}")))
        }
    }

    /// A matrix of `rows × cols` (either may be flexible: `None`).
    fn matrix(
        &self,
        parent: &FileNode,
        key: &str,
        field: &str,
        rows: Option<i32>,
        cols: Option<i32>,
    ) -> Result<Vec<Vec<f64>>, CalibError> {
        let n = self.node(parent, key, field)?;
        let m = n.mat().map_err(|e| {
            self.field(
                field,
                &format!("expected an !!opencv-matrix: {}", e.message),
            )
        })?;
        if m.empty() {
            return Err(self.field(
                field,
                "expected an !!opencv-matrix, found none or an empty one",
            ));
        }
        let shape_ok = rows.is_none_or(|r| r == m.rows()) && cols.is_none_or(|c| c == m.cols());
        if !shape_ok || m.channels() != 1 {
            let want = |d: Option<i32>| d.map_or("n".to_string(), |d| d.to_string());
            return Err(self.field(
                field,
                &format!(
                    "expected a {}x{} matrix, got {}x{} with {} channel(s)",
                    want(rows),
                    want(cols),
                    m.rows(),
                    m.cols(),
                    m.channels()
                ),
            ));
        }
        let mut d = Mat::default();
        m.convert_to(&mut d, CV_64F, 1.0, 0.0)
            .map_err(|e| self.field(field, &e.message))?;
        let mut out = Vec::with_capacity(d.rows() as usize);
        for i in 0..d.rows() {
            let mut row = Vec::with_capacity(d.cols() as usize);
            for j in 0..d.cols() {
                let v = *d
                    .at_2d::<f64>(i, j)
                    .map_err(|e| self.field(field, &e.message))?;
                if !v.is_finite() {
                    return Err(self.field(field, "every entry must be a finite number"));
                }
                row.push(v);
            }
            out.push(row);
        }
        Ok(out)
    }

    fn mat3(&self, parent: &FileNode, key: &str, field: &str) -> Result<[[f64; 3]; 3], CalibError> {
        let m = self.matrix(parent, key, field, Some(3), Some(3))?;
        Ok(std::array::from_fn(|i| std::array::from_fn(|j| m[i][j])))
    }

    fn vec3(&self, parent: &FileNode, key: &str, field: &str) -> Result<[f64; 3], CalibError> {
        let m = self.matrix(parent, key, field, None, None)?;
        let flat: Vec<f64> = m.into_iter().flatten().collect();
        <[f64; 3]>::try_from(flat.as_slice())
            .map_err(|_| self.field(field, &format!("expected 3 values, got {}", flat.len())))
    }

    fn camera(&self, node: &FileNode, i: usize) -> Result<CameraCalibration, CalibError> {
        let name_field = format!("cameras[{i}].name");
        let name = self
            .opt_string(node, "name", &name_field)?
            .filter(|n| !n.is_empty())
            .ok_or_else(|| self.field(&name_field, "missing"))?;
        let f = |k: &str| format!("cameras[{i}] ({name}).{k}");
        let camera_matrix = self.mat3(node, "camera_matrix", &f("camera_matrix"))?;
        let k = &camera_matrix;
        if !(k[0][0] > 0.0 && k[1][1] > 0.0 && k[1][0] == 0.0 && k[2] == [0.0, 0.0, 1.0]) {
            return Err(self.field(
                &f("camera_matrix"),
                "expected [fx s cx; 0 fy cy; 0 0 1] with positive focal lengths",
            ));
        }
        let d = self.matrix(
            node,
            "distortion_coefficients",
            &f("distortion_coefficients"),
            None,
            None,
        )?;
        let distortion: Vec<f64> = d.into_iter().flatten().collect();
        if ![4, 5, 8].contains(&distortion.len()) {
            return Err(self.field(
                &f("distortion_coefficients"),
                &format!(
                    "expected 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {}",
                    distortion.len()
                ),
            ));
        }
        let extrinsics = match self.opt_node(node, "rotation", &f("rotation"))? {
            None => None,
            Some(_) => {
                let rotation = self.mat3(node, "rotation", &f("rotation"))?;
                let r = Matrix3::from_fn(|a, b| rotation[a][b]);
                if (r * r.transpose() - Matrix3::identity()).norm() > 1e-6 || r.determinant() <= 0.0
                {
                    return Err(self.field(
                        &f("rotation"),
                        "expected a rotation matrix (orthonormal, determinant +1)",
                    ));
                }
                Some(Extrinsics {
                    rotation,
                    translation_mm: self.vec3(node, "translation_mm", &f("translation_mm"))?,
                    rms_px: self.number(node, "extrinsics_rms_px", &f("extrinsics_rms_px"))?,
                    date: self
                        .opt_string(node, "extrinsics_date", &f("extrinsics_date"))?
                        .unwrap_or_default(),
                })
            }
        };
        Ok(CameraCalibration {
            image_width: self.count(node, "image_width", &f("image_width"), 1.0)?,
            image_height: self.count(node, "image_height", &f("image_height"), 1.0)?,
            camera_matrix,
            distortion,
            rms_px: self.number(node, "rms_px", &f("rms_px"))?,
            views: self.count(node, "views", &f("views"), 0.0)?,
            date: self
                .opt_string(node, "date", &f("date"))?
                .unwrap_or_default(),
            extrinsics,
            name,
        })
    }
}

/// Now as ISO 8601 UTC, e.g. `2025-01-31T10:00:00Z` (for the `date` fields).
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    utc_date(secs)
}

/// Seconds since the Unix epoch as ISO 8601 UTC.
pub fn utc_date(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
pub(crate) mod tests;
