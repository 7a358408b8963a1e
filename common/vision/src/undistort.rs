//! Raw (distorted) pixels to ideal pinhole pixels with OpenCV's
//! `undistortPoints` (iterative variant, run to convergence, `P = K`), so the
//! triangulation works on a plain pinhole with the same intrinsics.

use opencv::calib3d::undistort_points_iter;
use opencv::core::{no_array, Mat, Point2d, TermCriteria, TermCriteria_Type, Vector};

use paul_common::calibration::CameraCalibration;

/// The ideal pinhole pixels of raw pixels `px` of camera `cal`.
pub fn undistort_pixels(cal: &CameraCalibration, px: &[[f64; 2]]) -> opencv::Result<Vec<[f64; 2]>> {
    if px.is_empty() {
        return Ok(Vec::new());
    }
    let src: Vector<Point2d> = px.iter().map(|p| Point2d::new(p[0], p[1])).collect();
    let mut dst: Vector<Point2d> = Vector::new();
    let k = Mat::from_slice_2d(&cal.camera_matrix)?;
    let d = Mat::from_slice_2d(&[cal.distortion.as_slice()])?;
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        1e-12,
    )?;
    undistort_points_iter(&src, &mut dst, &k, &d, &no_array(), &k, criteria)?;
    Ok(dst.iter().map(|p| [p.x, p.y]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::opencv_yaml::sample;

    /// OpenCV's distortion model, applied by hand.
    fn distort(cal: &CameraCalibration, x: f64, y: f64) -> [f64; 2] {
        let d = &cal.distortion;
        let (k1, k2, p1, p2, k3) = (d[0], d[1], d[2], d[3], d[4]);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        let xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
        let k = cal.camera_matrix;
        [k[0][0] * xd + k[0][2], k[1][1] * yd + k[1][2]]
    }

    #[test]
    fn inverts_the_distortion_model_across_the_image() {
        let cal = sample().cameras[0].clone();
        let k = cal.camera_matrix;
        let ideal: Vec<[f64; 2]> = [(-0.6, -0.35), (0.0, 0.0), (0.55, 0.3), (0.2, -0.3)]
            .iter()
            .map(|&(x, y)| [x, y])
            .collect();
        let raw: Vec<[f64; 2]> = ideal.iter().map(|p| distort(&cal, p[0], p[1])).collect();
        let out = undistort_pixels(&cal, &raw).unwrap();
        for (o, p) in out.iter().zip(&ideal) {
            let want = [k[0][0] * p[0] + k[0][2], k[1][1] * p[1] + k[1][2]];
            assert!(
                (o[0] - want[0]).abs() < 1e-3 && (o[1] - want[1]).abs() < 1e-3,
                "{o:?} vs {want:?}"
            );
        }
        assert!(undistort_pixels(&cal, &[]).unwrap().is_empty());
    }
}
