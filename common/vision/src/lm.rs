//! Levenberg–Marquardt over a rigid pose's six degrees of freedom (a turn
//! about the model's origin, then a shift), shared by the beacon's fits on
//! the blob centres ([`crate::rigid`]) and on what shows of each sphere
//! ([`crate::model_fit`]): each says how to measure a pose (its cost) and
//! the normal equations there; this moves the pose downhill.

use nalgebra::{Matrix6, UnitQuaternion, Vector3, Vector6};

/// A rigid pose: `p = rotation * p_model + translation`.
pub type Pose = (UnitQuaternion<f64>, Vector3<f64>);

/// The pose moved by `x` (rotation vector about the model's origin, then
/// translation).
pub fn moved(pose: &Pose, x: &Vector6<f64>) -> Pose {
    (
        UnitQuaternion::from_scaled_axis(Vector3::new(x[0], x[1], x[2])) * pose.0,
        pose.1 + Vector3::new(x[3], x[4], x[5]),
    )
}

/// Where the descent ended, with the normal matrix `JᵀJ` there (its
/// inverse is the pose's covariance, in the residuals' units).
pub struct Minimum {
    pub pose: Pose,
    pub jtj: Matrix6<f64>,
}

/// Moves `start` downhill for at most `iterations` steps: `cost` measures a
/// pose (`None`: not allowed, e.g. behind a camera), `normal` gives `JᵀJ`
/// and `Jᵀr` at one. `None` when the start itself cannot be measured.
pub fn minimise(
    start: Pose,
    iterations: usize,
    cost: impl Fn(&Pose) -> Option<f64>,
    normal: impl Fn(&Pose) -> Option<(Matrix6<f64>, Vector6<f64>)>,
) -> Option<Minimum> {
    let mut pose = start;
    let mut now = cost(&pose)?;
    let mut lambda = 1e-3;
    let mut jtj = Matrix6::zeros();
    for _ in 0..iterations {
        let Some((a, b)) = normal(&pose) else {
            break;
        };
        jtj = a;
        let mut improved = false;
        while lambda < 1e6 {
            let mut damped = jtj;
            for i in 0..6 {
                damped[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
            }
            let Some(step) = damped.cholesky().map(|c| c.solve(&-b)) else {
                lambda *= 10.0;
                continue;
            };
            let next = moved(&pose, &step);
            match cost(&next) {
                Some(c) if c < now => {
                    (pose, now) = (next, c);
                    lambda = (lambda * 0.1).max(1e-9);
                    improved = step.norm() >= 1e-10;
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !improved {
            break;
        }
    }
    Some(Minimum { pose, jtj })
}
