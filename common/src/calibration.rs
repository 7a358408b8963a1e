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
//!
//! One reader and one writer for every process (the triangulator, the
//! viewer's scene, `paulctl calibrate`), in plain Rust: OpenCV's
//! `FileStorage` reads what [`Calibration::save`] writes and this reads what
//! OpenCV writes (both checked by paul-vision's tests, which link OpenCV).

mod yaml;

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use yaml::{Document, Emitter, Node};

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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

/// One camera's calibration (also the reply of `<ns>/triangulator/intrinsics`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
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
        let text = std::fs::read_to_string(path).map_err(|e| CalibError::Unreadable {
            file: path.to_path_buf(),
            detail: e.to_string(),
        })?;
        Self::parse(&text, path)
    }

    /// Parses the text of the file at `path` (named in the errors).
    pub fn parse(text: &str, path: &Path) -> Result<Calibration, CalibError> {
        let doc = Document::parse(text).map_err(|detail| CalibError::Unreadable {
            file: path.to_path_buf(),
            detail,
        })?;
        let root = doc.root();
        let r = Reader { file: path };
        let rig = r.opt_string(root, "rig", "rig")?.unwrap_or_default();
        let cams = r.node(root, "cameras", "cameras")?;
        let Some(cams) = cams.as_seq() else {
            return Err(r.field("cameras", "expected a sequence of cameras"));
        };
        let cameras = cams
            .iter()
            .enumerate()
            .map(|(i, node)| r.camera(*node, i))
            .collect::<Result<_, _>>()?;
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
        std::fs::write(&tmp, self.to_yaml()).map_err(|e| write(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| write(e.to_string()))
    }

    /// The file's text, laid out as OpenCV's `FileStorage` writes it.
    pub fn to_yaml(&self) -> String {
        let mut y = Emitter::new();
        y.string("rig", &self.rig);
        y.start_seq("cameras");
        for c in &self.cameras {
            y.start_item();
            y.string("name", &c.name);
            y.int("image_width", c.image_width);
            y.int("image_height", c.image_height);
            y.matrix("camera_matrix", 3, 3, c.camera_matrix.iter().flatten());
            y.matrix(
                "distortion_coefficients",
                1,
                c.distortion.len(),
                &c.distortion,
            );
            y.real("rms_px", c.rms_px);
            y.int("views", c.views);
            y.string("date", &c.date);
            if let Some(e) = &c.extrinsics {
                y.matrix("rotation", 3, 3, e.rotation.iter().flatten());
                y.matrix("translation_mm", 3, 1, &e.translation_mm);
                y.matrix("position_mm", 3, 1, &e.position_mm());
                y.real("extrinsics_rms_px", e.rms_px);
                y.string("extrinsics_date", &e.date);
            }
            y.end_item();
        }
        y.finish()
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

    fn node<'n>(&self, parent: Node<'n>, key: &str, field: &str) -> Result<Node<'n>, CalibError> {
        parent.get(key).ok_or_else(|| self.field(field, "missing"))
    }

    fn opt_string(
        &self,
        parent: Node,
        key: &str,
        field: &str,
    ) -> Result<Option<String>, CalibError> {
        match parent.get(key) {
            None => Ok(None),
            Some(n) => n
                .as_str()
                .map(|s| Some(s.to_string()))
                .ok_or_else(|| self.field(field, "expected a string")),
        }
    }

    fn number(&self, parent: Node, key: &str, field: &str) -> Result<f64, CalibError> {
        let v = self
            .node(parent, key, field)?
            .as_f64()
            .ok_or_else(|| self.field(field, "expected a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.field(field, "expected a finite number"))
        }
    }

    fn count(&self, parent: Node, key: &str, field: &str, min: f64) -> Result<u32, CalibError> {
        let v = self.number(parent, key, field)?;
        if v.fract() == 0.0 && v >= min && v <= u32::MAX as f64 {
            Ok(v as u32)
        } else {
            Err(self.field(field, &format!("expected a whole number ≥ {min}, got {v}")))
        }
    }

    /// A matrix of `rows × cols` (either may be flexible: `None`), row-major.
    fn matrix(
        &self,
        parent: Node,
        key: &str,
        field: &str,
        rows: Option<usize>,
        cols: Option<usize>,
    ) -> Result<Vec<f64>, CalibError> {
        let m = self
            .node(parent, key, field)?
            .as_matrix()
            .map_err(|why| self.field(field, &format!("expected an !!opencv-matrix: {why}")))?;
        let shape_ok = rows.is_none_or(|r| r == m.rows) && cols.is_none_or(|c| c == m.cols);
        if !shape_ok {
            let want = |d: Option<usize>| d.map_or("n".to_string(), |d| d.to_string());
            return Err(self.field(
                field,
                &format!(
                    "expected a {}x{} matrix, got {}x{}",
                    want(rows),
                    want(cols),
                    m.rows,
                    m.cols
                ),
            ));
        }
        if m.data.iter().any(|v| !v.is_finite()) {
            return Err(self.field(field, "every entry must be a finite number"));
        }
        Ok(m.data)
    }

    fn mat3(&self, parent: Node, key: &str, field: &str) -> Result<[[f64; 3]; 3], CalibError> {
        let m = self.matrix(parent, key, field, Some(3), Some(3))?;
        Ok(std::array::from_fn(|i| {
            std::array::from_fn(|j| m[3 * i + j])
        }))
    }

    fn vec3(&self, parent: Node, key: &str, field: &str) -> Result<[f64; 3], CalibError> {
        let flat = self.matrix(parent, key, field, None, None)?;
        <[f64; 3]>::try_from(flat.as_slice())
            .map_err(|_| self.field(field, &format!("expected 3 values, got {}", flat.len())))
    }

    fn camera(&self, node: Node, i: usize) -> Result<CameraCalibration, CalibError> {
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
        let distortion = self.matrix(
            node,
            "distortion_coefficients",
            &f("distortion_coefficients"),
            None,
            None,
        )?;
        if ![4, 5, 8].contains(&distortion.len()) {
            return Err(self.field(
                &f("distortion_coefficients"),
                &format!(
                    "expected 4, 5 or 8 coefficients (k1 k2 p1 p2 [k3 [k4 k5 k6]]), got {}",
                    distortion.len()
                ),
            ));
        }
        let extrinsics = match node.get("rotation") {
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

/// At least this many board views for a lens calibration.
pub const MIN_VIEWS: usize = 8;

/// Now as ISO 8601 UTC, e.g. `2025-01-31T10:00:00Z` (for the `date` fields).
pub fn utc_now() -> String {
    crate::utc::iso_seconds(crate::now_ns() / 1_000_000_000)
}

#[cfg(test)]
mod tests;
