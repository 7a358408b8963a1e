//! Rigid fit of the beacon's known sphere geometry to the triangulated
//! centres (Kabsch): the rotation and translation that carry the model
//! points (beacon frame) onto the measured points (rig frame) with the least
//! squared distance, and the fit's RMS residual.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// A rigid transform `p_rig = rotation * p_model + translation` and how well
/// it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
    /// RMS distance between the fitted model points and the measured ones, mm.
    pub rms_mm: f64,
}

/// Fits `model` onto `measured` (same order, at least three points, not all
/// collinear). `None` when the points do not fix a rotation.
pub fn fit(model: &[Vector3<f64>], measured: &[Vector3<f64>]) -> Option<RigidFit> {
    if model.len() != measured.len() || model.len() < 3 {
        return None;
    }
    let n = model.len() as f64;
    let cm = model.iter().sum::<Vector3<f64>>() / n;
    let cp = measured.iter().sum::<Vector3<f64>>() / n;
    let mut h = Matrix3::zeros();
    for (m, p) in model.iter().zip(measured) {
        h += (m - cm) * (p - cp).transpose();
    }
    let svd = h.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    // Two singular values near zero: the points are collinear.
    let mut s = svd.singular_values.as_slice().to_vec();
    s.sort_by(|a, b| b.total_cmp(a));
    if s[1] <= 1e-9 * s[0].max(1e-300) {
        return None;
    }
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let fix = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d));
    let r = v * fix * u.transpose();
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    let translation = cp - rotation * cm;
    let sq: f64 = model
        .iter()
        .zip(measured)
        .map(|(m, p)| (rotation * m + translation - p).norm_squared())
        .sum();
    Some(RigidFit {
        rotation,
        translation,
        rms_mm: (sq / n).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> Vec<Vector3<f64>> {
        vec![
            Vector3::zeros(),
            Vector3::new(25.0, 0.0, 0.0),
            Vector3::new(0.0, 25.0, 0.0),
        ]
    }

    #[test]
    fn recovers_a_known_transform() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.7, 2.1);
        let t = Vector3::new(10.0, -40.0, -380.0);
        let measured: Vec<_> = model().iter().map(|m| q * m + t).collect();
        let f = fit(&model(), &measured).unwrap();
        assert!(f.rotation.angle_to(&q) < 1e-9);
        assert!((f.translation - t).norm() < 1e-9);
        assert!(f.rms_mm < 1e-9);
    }

    #[test]
    fn never_returns_a_reflection() {
        // Mirror the measured points: the best proper rotation still has det +1.
        let measured: Vec<_> = model()
            .iter()
            .map(|m| Vector3::new(m.x, -m.y, m.z))
            .collect();
        let f = fit(&model(), &measured).unwrap();
        assert!((f.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn misfit_shows_in_the_residual() {
        let mut measured = model();
        measured[1].x += 6.0;
        let f = fit(&model(), &measured).unwrap();
        assert!(f.rms_mm > 1.0, "{}", f.rms_mm);
    }

    #[test]
    fn collinear_or_short_input_has_no_fit() {
        let line = vec![
            Vector3::zeros(),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(2.0, 0.0, 0.0),
        ];
        assert!(fit(&line, &line).is_none());
        assert!(fit(&model()[..2], &model()[..2]).is_none());
    }
}
