//! The beacon's pose refined on the pixels: its six degrees of freedom moved
//! (Levenberg–Marquardt, started from the Kabsch fit of the triangulated
//! centres) until its three spheres, placed by the known geometry and
//! projected into every camera that saw them, land on the blob centres.
//! Fitting the rigid beacon to the pixels weighs each camera's depth
//! uncertainty as the pixels do, where a 3-D fit of three separately
//! triangulated centres counts every direction alike; so the orientation,
//! fixed by points only 25 mm apart, comes out nearer the truth. Each
//! residual is divided by its view's `sigma_px`, so a blob the detector
//! placed less surely (crowded by another sphere's image) pulls the pose
//! less; the residuals reported are in pixels.

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3, Vector6};

use crate::lm;
use crate::triangulate::View;

/// One blob used by the fit: which model point (sphere) it shows, and in
/// which view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    pub sphere: usize,
    pub view: View,
}

/// A rigid pose `p_rig = rotation * p_model + translation` and its residuals.
#[derive(Debug, Clone, PartialEq)]
pub struct RigidPose {
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
    /// Reprojection error of each observation, px, in their order.
    pub residuals_px: Vec<f64>,
    pub rms_px: f64,
}

/// Iterations at most.
const ITERATIONS: usize = 20;

fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Residuals (2 per observation) of a pose, `None` when a point lands
/// behind its camera.
fn residuals(
    model: &[Vector3<f64>],
    obs: &[Observation],
    q: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
) -> Option<Vec<[f64; 2]>> {
    obs.iter()
        .map(|o| {
            let p = o.view.project(&(q * model[o.sphere] + t))?;
            let w = 1.0 / o.view.sigma_px;
            Some([w * (p.x - o.view.px[0]), w * (p.y - o.view.px[1])])
        })
        .collect()
}

fn cost(r: &[[f64; 2]]) -> f64 {
    r.iter().map(|e| e[0] * e[0] + e[1] * e[1]).sum()
}

/// Refines `start` (rotation, translation) so that the `model` points
/// project onto the observations. Needs at least four observations (eight
/// residuals for six unknowns, and some slack); `None` when there are fewer,
/// or a point ends behind a camera.
pub fn refine(
    model: &[Vector3<f64>],
    obs: &[Observation],
    start: (UnitQuaternion<f64>, Vector3<f64>),
) -> Option<RigidPose> {
    if obs.len() < 4 || obs.iter().any(|o| o.sphere >= model.len()) {
        return None;
    }
    let normal = |(q, t): &(UnitQuaternion<f64>, Vector3<f64>)| {
        let r = residuals(model, obs, q, t)?;
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        for (o, e) in obs.iter().zip(&r) {
            let a = q * model[o.sphere];
            let c = o.view.r * (a + t) + o.view.t;
            let p = o.view.k * c;
            // d(u, v)/d(camera point): (K_row - pixel * K_row2) / p_z.
            let (u, v) = (p.x / p.z, p.y / p.z);
            let w = 1.0 / o.view.sigma_px;
            let du = w * (o.view.k.row(0) - u * o.view.k.row(2)) / p.z;
            let dv = w * (o.view.k.row(1) - v * o.view.k.row(2)) / p.z;
            // d(camera point)/d(omega, tau) = R_c [-[a]x | I].
            let d_omega = o.view.r * -skew(&a);
            let d_tau = o.view.r;
            for (row, res) in [(du, e[0]), (dv, e[1])] {
                let jo = row * d_omega;
                let jt = row * d_tau;
                let j = Vector6::new(jo[0], jo[1], jo[2], jt[0], jt[1], jt[2]);
                jtj += j * j.transpose();
                jtr += j * res;
            }
        }
        Some((jtj, jtr))
    };
    let end = lm::minimise(
        start,
        ITERATIONS,
        |(q, t)| residuals(model, obs, q, t).map(|r| cost(&r)),
        normal,
    )?;
    let (q, t) = end.pose;
    let r = residuals(model, obs, &q, &t)?;
    // Back from standard errors to pixels.
    let r: Vec<[f64; 2]> = r
        .iter()
        .zip(obs)
        .map(|(e, o)| [e[0] * o.view.sigma_px, e[1] * o.view.sigma_px])
        .collect();
    let residuals_px: Vec<f64> = r.iter().map(|e| e[0].hypot(e[1])).collect();
    let rms_px = (cost(&r) / r.len() as f64).sqrt();
    Some(RigidPose {
        rotation: q,
        translation: t,
        residuals_px,
        rms_px,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::BeaconGeometry;

    fn model() -> [Vector3<f64>; 3] {
        BeaconGeometry {
            sphere_offset_mm: 25.0,
            ..BeaconGeometry::default()
        }
        .model()
    }

    /// Two cameras 400 mm apart looking at the origin from 600 mm.
    fn cams() -> Vec<(Matrix3<f64>, Vector3<f64>)> {
        [-200.0f64, 200.0]
            .iter()
            .map(|&x| {
                let eye = Vector3::new(x, 0.0, 600.0);
                let r = nalgebra::Rotation3::look_at_lh(&(-eye), &Vector3::y());
                let r = *r.matrix();
                (r, -(r * eye))
            })
            .collect()
    }

    fn observe(q: &UnitQuaternion<f64>, t: &Vector3<f64>, noise: f64) -> Vec<Observation> {
        let k = Matrix3::new(1400.0, 0.0, 960.0, 0.0, 1400.0, 540.0, 0.0, 0.0, 1.0);
        let mut out = Vec::new();
        for (i, (r, ct)) in cams().into_iter().enumerate() {
            for (s, m) in model().iter().enumerate() {
                let mut v = View {
                    k,
                    r,
                    t: ct,
                    px: [0.0; 2],
                    sigma_px: 1.0,
                };
                let p = v.project(&(q * m + t)).unwrap();
                // A deterministic wobble standing in for detection noise.
                let w = noise * (((i * 3 + s) as f64) * 1.7).sin();
                v.px = [p.x + w, p.y - w];
                out.push(Observation { sphere: s, view: v });
            }
        }
        out
    }

    #[test]
    fn exact_pixels_give_the_true_pose_from_a_rough_start() {
        let q = UnitQuaternion::from_euler_angles(0.4, -0.3, 1.2);
        let t = Vector3::new(10.0, -20.0, 30.0);
        let start = (
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.3),
            t + Vector3::new(3.0, -2.0, 5.0),
        );
        let fit = refine(&model(), &observe(&q, &t, 0.0), start).unwrap();
        assert!(fit.rotation.angle_to(&q).to_degrees() < 1e-6, "{fit:?}");
        assert!((fit.translation - t).norm() < 1e-6, "{fit:?}");
        assert!(fit.rms_px < 1e-6, "{fit:?}");
    }

    #[test]
    fn a_pixel_off_its_epipolar_line_shows_in_the_residuals() {
        // The cameras sit side by side: a blob moved up in one view cannot
        // be explained by any pose (moved sideways, it could: a depth).
        let q = UnitQuaternion::identity();
        let t = Vector3::zeros();
        let mut obs = observe(&q, &t, 0.0);
        obs[4].view.px[1] += 30.0;
        let fit = refine(&model(), &obs, (q, t)).unwrap();
        assert!(fit.rms_px > 2.0, "{fit:?}");
        let clean = refine(&model(), &observe(&q, &t, 0.5), (q, t)).unwrap();
        assert!(clean.rms_px < 1.0, "{clean:?}");
    }

    #[test]
    fn an_uncertain_blob_pulls_the_pose_less() {
        // One blob 3 px off: counted like the others it tilts the beacon;
        // given its larger standard error, much less.
        let q = UnitQuaternion::from_euler_angles(0.2, 0.1, -0.4);
        let t = Vector3::new(5.0, 8.0, -12.0);
        let mut obs = observe(&q, &t, 0.0);
        obs[1].view.px[0] += 3.0;
        let tilt = |obs: &[Observation]| {
            let fit = refine(&model(), obs, (q, t)).unwrap();
            (fit.rotation.angle_to(&q).to_degrees(), fit)
        };
        let (even, _) = tilt(&obs);
        for (i, o) in obs.iter_mut().enumerate() {
            o.view.sigma_px = if i == 1 { 1.0 } else { 0.1 };
        }
        let (weighted, fit) = tilt(&obs);
        assert!(even > 1.0, "{even}");
        assert!(weighted < 0.2 * even, "{weighted} vs {even}");
        // The residuals stay in pixels: the moved blob keeps most of its 3 px.
        assert!(fit.residuals_px[1] > 2.0, "{fit:?}");
    }

    #[test]
    fn too_few_observations_give_none() {
        let obs = observe(&UnitQuaternion::identity(), &Vector3::zeros(), 0.0);
        assert!(refine(
            &model(),
            &obs[..3],
            (UnitQuaternion::identity(), Vector3::zeros())
        )
        .is_none());
    }
}
