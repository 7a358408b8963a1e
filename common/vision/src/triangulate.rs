//! One point from N ≥ 2 calibrated views: a linear (DLT) estimate in
//! normalised image coordinates, refined by Gauss–Newton on the reprojection
//! error in (undistorted) pixels, and the per-view residuals for the gate.

use nalgebra::{Matrix3, Matrix3x4, OMatrix, Vector2, Vector3, U4};

/// One camera's view of a point: the camera (intrinsics `k`, rig → camera
/// `r`, `t` in mm, OpenCV's `X_c = R X + t`) and the point's undistorted
/// pixel (an ideal pinhole pixel with the same `k`), with the pixel's
/// standard error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    pub k: Matrix3<f64>,
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
    pub px: [f64; 2],
    /// Standard error of `px`, pixels: how far the detector's centre may
    /// be off (the beacon's fit on the pixels weighs each view by it).
    pub sigma_px: f64,
}

impl View {
    /// The pinhole pixel of a rig-frame point, or `None` behind the camera.
    pub fn project(&self, x: &Vector3<f64>) -> Option<Vector2<f64>> {
        let c = self.r * x + self.t;
        if c.z <= 1e-9 {
            return None;
        }
        let p = self.k * (c / c.z);
        Some(Vector2::new(p.x, p.y))
    }

    fn residual(&self, x: &Vector3<f64>) -> Option<Vector2<f64>> {
        self.project(x)
            .map(|p| p - Vector2::new(self.px[0], self.px[1]))
    }
}

/// A triangulated point and its reprojection residuals.
#[derive(Debug, Clone, PartialEq)]
pub struct Triangulated {
    /// Rig frame, mm.
    pub point: Vector3<f64>,
    /// Reprojection error in each view, pixels, in the order of the views.
    pub residuals_px: Vec<f64>,
    /// RMS of the residuals, pixels.
    pub rms_px: f64,
}

/// Gauss–Newton iterations at most.
const GN_ITERATIONS: usize = 10;
/// Rays closer to parallel than this (about 1°) fix no point.
const MIN_RAY_ANGLE_RAD: f64 = 0.017;

/// The widest angle between two views' rays through their pixels.
fn max_ray_angle_rad(views: &[View]) -> Option<f64> {
    let rays = views
        .iter()
        .map(|v| {
            let n = v.k.try_inverse()? * Vector3::new(v.px[0], v.px[1], 1.0);
            (v.r.transpose() * n).try_normalize(1e-12)
        })
        .collect::<Option<Vec<_>>>()?;
    let mut widest = 0.0f64;
    for (i, a) in rays.iter().enumerate() {
        for b in &rays[i + 1..] {
            widest = widest.max(a.dot(b).clamp(-1.0, 1.0).acos());
        }
    }
    Some(widest)
}

/// Triangulates one point seen in `views` (two or more). `None` when fewer
/// than two views are given, the rays are (nearly) parallel, or the point
/// lands behind a camera.
pub fn triangulate(views: &[View]) -> Option<Triangulated> {
    if views.len() < 2 || max_ray_angle_rad(views)? < MIN_RAY_ANGLE_RAD {
        return None;
    }
    let mut x = dlt(views)?;
    for _ in 0..GN_ITERATIONS {
        let step = gauss_newton_step(views, &x)?;
        x += step;
        if step.norm() < 1e-9 {
            break;
        }
    }
    let residuals_px = views
        .iter()
        .map(|v| v.residual(&x).map(|r| r.norm()))
        .collect::<Option<Vec<f64>>>()?;
    let rms_px =
        (residuals_px.iter().map(|r| r * r).sum::<f64>() / residuals_px.len() as f64).sqrt();
    Some(Triangulated {
        point: x,
        residuals_px,
        rms_px,
    })
}

/// The linear estimate: the homogeneous least-squares solution of
/// `x P₃ − P₁ = 0`, `y P₃ − P₂ = 0` per view, with `P = [R | t]` in
/// normalised coordinates (t in metres so the columns are comparable).
fn dlt(views: &[View]) -> Option<Vector3<f64>> {
    let mut a = OMatrix::<f64, nalgebra::Dyn, U4>::zeros(2 * views.len());
    for (i, v) in views.iter().enumerate() {
        let k_inv = v.k.try_inverse()?;
        let n = k_inv * Vector3::new(v.px[0], v.px[1], 1.0);
        let (x, y) = (n.x / n.z, n.y / n.z);
        let mut p = Matrix3x4::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&v.r);
        p.set_column(3, &(v.t / 1000.0));
        a.set_row(2 * i, &(p.row(2) * x - p.row(0)));
        a.set_row(2 * i + 1, &(p.row(2) * y - p.row(1)));
    }
    let svd = (a.transpose() * a).svd(false, true);
    let v_t = svd.v_t?;
    let (i_min, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = v_t.row(i_min);
    if h[3].abs() < 1e-12 {
        return None;
    }
    let point = Vector3::new(h[0], h[1], h[2]) / h[3] * 1000.0;
    point.iter().all(|c| c.is_finite()).then_some(point)
}

/// One Gauss–Newton step on the stacked pixel residuals.
fn gauss_newton_step(views: &[View], x: &Vector3<f64>) -> Option<Vector3<f64>> {
    let mut jtj = Matrix3::zeros();
    let mut jtr = Vector3::zeros();
    for v in views {
        let c = v.r * x + v.t;
        if c.z <= 1e-9 {
            return None;
        }
        let (fx, fy, s) = (v.k[(0, 0)], v.k[(1, 1)], v.k[(0, 1)]);
        // d(pixel)/d(camera point), then through R.
        let iz = 1.0 / c.z;
        let du = Vector3::new(fx * iz, s * iz, -(fx * c.x + s * c.y) * iz * iz);
        let dv = Vector3::new(0.0, fy * iz, -fy * c.y * iz * iz);
        let ju = v.r.transpose() * du;
        let jv = v.r.transpose() * dv;
        let r = v.residual(x)?;
        jtj += ju * ju.transpose() + jv * jv.transpose();
        jtr += ju * r.x + jv * r.y;
    }
    let step = -(jtj.try_inverse()? * jtr);
    step.iter().all(|c| c.is_finite()).then_some(step)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k() -> Matrix3<f64> {
        Matrix3::new(1400.0, 0.0, 960.0, 0.0, 1400.0, 540.0, 0.0, 0.0, 1.0)
    }

    /// A camera at `eye` looking at the origin-ish point `aim`.
    fn cam(eye: Vector3<f64>, aim: Vector3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
        let z = (aim - eye).normalize();
        let x = z.cross(&Vector3::z()).normalize();
        let y = z.cross(&x);
        let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
        (r, -(r * eye))
    }

    fn views_of(x: &Vector3<f64>, noise: &[[f64; 2]]) -> Vec<View> {
        let aim = Vector3::new(0.0, 0.0, -220.0);
        let eyes = [
            Vector3::new(950.0, -250.0, -150.0),
            Vector3::new(250.0, 950.0, -160.0),
            Vector3::new(-700.0, -700.0, -100.0),
        ];
        eyes.iter()
            .zip(noise)
            .map(|(e, n)| {
                let (r, t) = cam(*e, aim);
                let mut v = View {
                    k: k(),
                    r,
                    t,
                    px: [0.0; 2],
                    sigma_px: 1.0,
                };
                let p = v.project(x).unwrap();
                v.px = [p.x + n[0], p.y + n[1]];
                v
            })
            .collect()
    }

    #[test]
    fn exact_views_give_the_point() {
        let x = Vector3::new(35.0, -60.0, -370.0);
        for n in [2, 3] {
            let t = triangulate(&views_of(&x, &[[0.0; 2]; 3])[..n]).unwrap();
            assert!((t.point - x).norm() < 1e-6, "{n} views: {:?}", t.point);
            assert!(t.rms_px < 1e-6);
        }
    }

    #[test]
    fn refinement_lowers_the_reprojection_error_below_the_linear_one() {
        let x = Vector3::new(-80.0, 40.0, -330.0);
        let views = views_of(&x, &[[0.4, -0.3], [-0.2, 0.5], [0.3, 0.3]]);
        let lin = dlt(&views).unwrap();
        let t = triangulate(&views).unwrap();
        let rms = |p: &Vector3<f64>| {
            views
                .iter()
                .map(|v| v.residual(p).unwrap().norm_squared())
                .sum::<f64>()
        };
        assert!(rms(&t.point) <= rms(&lin) + 1e-12);
        assert!((t.point - x).norm() < 1.0, "{:?}", t.point);
        assert_eq!(t.residuals_px.len(), 3);
    }

    #[test]
    fn a_bad_view_shows_in_its_residual() {
        let x = Vector3::new(0.0, 0.0, -390.0);
        // Off the epipolar line (the cameras sit at about the same height, so
        // their epipolar lines run across the image: a vertical error shows).
        let views = views_of(&x, &[[0.0, 0.0], [0.0, 25.0]]);
        let t = triangulate(&views[..2]).unwrap();
        assert!(t.rms_px > 5.0, "{}", t.rms_px);
    }

    #[test]
    fn one_view_or_parallel_rays_give_nothing() {
        let x = Vector3::new(0.0, 0.0, -390.0);
        let views = views_of(&x, &[[0.0; 2]; 3]);
        assert!(triangulate(&views[..1]).is_none());
        assert!(triangulate(&[views[0], views[0]]).is_none());
    }
}
