//! The virtual camera model: a pinhole with OpenCV's radial (k1, k2, k3) and
//! tangential (p1, p2) distortion, exactly as `cv::projectPoints` applies it,
//! so that an OpenCV calibration of rendered checkerboards recovers these
//! numbers.
//!
//! Conventions (OpenCV's): the extrinsics map the rig frame to the camera
//! frame, `X_c = R X_w + t`; the camera looks along +z, x to the right, y
//! down; pixel `(u, v)` integer coordinates are pixel centres.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use super::RenderError;

/// How far beyond the image's corners a point still counts as in the lens's
/// field, as a factor of their undistorted radius.
pub const FIELD_MARGIN: f64 = 1.25;

/// Focal lengths and principal point, pixels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

/// Lens distortion, OpenCV's model. [`Distortion::opencv_coeffs`] gives them
/// in OpenCV's order `(k1, k2, p1, p2, k3)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// No distortion.
    pub const NONE: Distortion = Distortion {
        k1: 0.0,
        k2: 0.0,
        p1: 0.0,
        p2: 0.0,
        k3: 0.0,
    };

    /// `[k1, k2, p1, p2, k3]`, the order of OpenCV's `distCoeffs`.
    pub fn opencv_coeffs(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Distorts normalised image coordinates `(x, y) = (X/Z, Y/Z)`.
    pub fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Inverts [`Distortion::apply`] by fixed-point iteration, as OpenCV's
    /// `undistortPoints` does (more iterations, so it converges further).
    pub fn remove(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            x = (xd - dx) / radial;
            y = (yd - dy) / radial;
        }
        (x, y)
    }
}

/// A calibrated camera: image size, intrinsics, distortion and pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub width: u32,
    pub height: u32,
    pub intrinsics: Intrinsics,
    pub distortion: Distortion,
    /// Rig → camera rotation, row-major (`X_c = R X_w + t`).
    pub rotation: [[f64; 3]; 3],
    /// Rig → camera translation, mm.
    pub translation: [f64; 3],
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` (rig frame) appearing
    /// up in the image. Fails when `eye == target` or `up` is parallel to the
    /// viewing direction, or the image size or focal lengths are not positive.
    pub fn look_at(
        eye: [f64; 3],
        target: [f64; 3],
        up: [f64; 3],
        size: (u32, u32),
        intrinsics: Intrinsics,
        distortion: Distortion,
    ) -> Result<Camera, RenderError> {
        let e = Vector3::from(eye);
        let z = (Vector3::from(target) - e)
            .try_normalize(1e-9)
            .ok_or_else(|| RenderError::BadCamera("eye and target coincide".into()))?;
        let x = z
            .cross(&Vector3::from(up))
            .try_normalize(1e-9)
            .ok_or_else(|| RenderError::BadCamera("up is parallel to the view".into()))?;
        let y = z.cross(&x);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        let t = -(r * e);
        let cam = Camera {
            width: size.0,
            height: size.1,
            intrinsics,
            distortion,
            rotation: rows_of(&r),
            translation: t.into(),
        };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks the size, focal lengths, finiteness and that the rotation is
    /// orthonormal.
    pub fn validate(&self) -> Result<(), RenderError> {
        let i = &self.intrinsics;
        if self.width == 0 || self.height == 0 {
            return Err(RenderError::BadCamera("image size must be positive".into()));
        }
        if !(i.fx > 0.0 && i.fy > 0.0 && i.cx.is_finite() && i.cy.is_finite()) {
            return Err(RenderError::BadCamera(
                "focal lengths must be positive".into(),
            ));
        }
        let d = self.distortion.opencv_coeffs();
        if !d
            .iter()
            .chain(self.translation.iter())
            .all(|v| v.is_finite())
        {
            return Err(RenderError::BadCamera("non-finite parameter".into()));
        }
        let r = self.rotation_matrix();
        if !((r * r.transpose() - Matrix3::identity()).norm() < 1e-6 && r.determinant() > 0.0) {
            return Err(RenderError::BadCamera("rotation is not a rotation".into()));
        }
        Ok(())
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> Matrix3<f64> {
        let r = &self.rotation;
        Matrix3::from_fn(|i, j| r[i][j])
    }

    /// OpenCV's Rodrigues vector `rvec` of the rotation.
    pub fn rvec(&self) -> [f64; 3] {
        Rotation3::from_matrix_unchecked(self.rotation_matrix())
            .scaled_axis()
            .into()
    }

    /// OpenCV's 3×3 camera matrix `K`, row-major.
    pub fn camera_matrix(&self) -> [[f64; 3]; 3] {
        let i = &self.intrinsics;
        [[i.fx, 0.0, i.cx], [0.0, i.fy, i.cy], [0.0, 0.0, 1.0]]
    }

    /// The camera centre in the rig frame, mm (`-Rᵀ t`).
    pub fn centre(&self) -> [f64; 3] {
        (-(self.rotation_matrix().transpose() * Vector3::from(self.translation))).into()
    }

    /// A rig-frame point in the camera frame.
    pub fn to_camera(&self, p: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let t = &self.translation;
        let row = |i: usize| r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + t[i];
        [row(0), row(1), row(2)]
    }

    /// A camera-frame direction in the rig frame (`Rᵀ d`).
    pub fn dir_to_rig(&self, d: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        let col = |j: usize| r[0][j] * d[0] + r[1][j] * d[1] + r[2][j] * d[2];
        [col(0), col(1), col(2)]
    }

    /// Pixel of a camera-frame point, or `None` when it is not in front of
    /// the camera.
    pub fn project_camera(&self, pc: [f64; 3]) -> Option<[f64; 2]> {
        if pc[2] <= 1e-6 {
            return None;
        }
        let (xd, yd) = self.distortion.apply(pc[0] / pc[2], pc[1] / pc[2]);
        let i = &self.intrinsics;
        Some([i.fx * xd + i.cx, i.fy * yd + i.cy])
    }

    /// Pixel of a rig-frame point (mm), distortion applied, or `None` when it
    /// is behind the camera. The pixel may lie outside the image.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        self.project_camera(self.to_camera(p))
    }

    /// The largest undistorted normalised radius (tangent of the off-axis
    /// angle) of the image's corners.
    pub fn field_radius(&self) -> f64 {
        let (w, h) = (self.width as f64 - 0.5, self.height as f64 - 0.5);
        [[-0.5, -0.5], [w, -0.5], [-0.5, h], [w, h]]
            .iter()
            .map(|&[u, v]| {
                let r = self.pixel_ray(u, v);
                r[0].hypot(r[1])
            })
            .fold(0.0, f64::max)
    }

    /// Like [`Camera::project_camera`], but `None` beyond `field` (an
    /// undistorted normalised radius, e.g. [`FIELD_MARGIN`] ×
    /// [`Camera::field_radius`]): out there the distortion polynomial is
    /// meaningless and can fold far-off points back into the image.
    pub fn project_camera_in_field(&self, pc: [f64; 3], field: f64) -> Option<[f64; 2]> {
        if pc[2] <= 1e-6 || pc[0].hypot(pc[1]) > field * pc[2] {
            return None;
        }
        self.project_camera(pc)
    }

    /// Pixel of a rig-frame point the lens can see (within [`FIELD_MARGIN`]
    /// of the image's field), else `None`.
    pub fn project_in_field(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        self.project_camera_in_field(self.to_camera(p), FIELD_MARGIN * self.field_radius())
    }

    /// The viewing ray of a pixel: a camera-frame direction with z = 1
    /// (distortion removed).
    pub fn pixel_ray(&self, u: f64, v: f64) -> [f64; 3] {
        let i = &self.intrinsics;
        let (x, y) = self.distortion.remove((u - i.cx) / i.fx, (v - i.cy) / i.fy);
        [x, y, 1.0]
    }

    /// Whether a pixel position lies inside the image.
    pub fn in_image(&self, px: [f64; 2]) -> bool {
        px[0] >= -0.5
            && px[1] >= -0.5
            && px[0] < self.width as f64 - 0.5
            && px[1] < self.height as f64 - 0.5
    }
}

/// The rows of a matrix.
fn rows_of(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]))
}
