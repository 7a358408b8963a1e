//! The beacon's pose fitted to what every camera sees of it: its three
//! spheres, placed by the known geometry, projected as discs into each
//! camera and drawn nearest first; the six degrees of freedom moved
//! (Levenberg–Marquardt) until each disc's centre lands on the sphere's
//! placed centre where the camera placed one, and the part of the disc
//! left in view lands on the part of that colour the camera saw where it
//! could not ([`paul_common::msg::BlobPart`]: its centroid). A sphere
//! mostly behind another counts with the part that shows, so poses where
//! the spheres' images overlap (nearly all, with the paper's cameras) are
//! measured from all of them.
//!
//! The fit also says how well it explains the images (each camera's RMS
//! misfit, pixels), how surely it fixes the pose (standard errors of the
//! orientation and the position from the fit's curvature), and how much of
//! each sphere it expects each camera to see; [`crate::pose`] gates on
//! these.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, UnitQuaternion, Vector3, Vector6};

use crate::lm::{self, moved, Pose};
use crate::visible::{visible, Disc};

/// A camera as the fit sees it: pinhole intrinsics and the rig-to-camera
/// transform (undistorted pixels).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitCamera {
    pub k: Matrix3<f64>,
    pub r: Matrix3<f64>,
    pub t: Vector3<f64>,
}

/// What one camera saw of one sphere, undistorted pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sighting {
    /// Its centre, placed, with its standard error.
    Centre { px: [f64; 2], sigma_px: f64 },
    /// Only the part of it in view: its centroid and area.
    Part { px: [f64; 2], area_px: f64 },
}

/// What one camera saw of each sphere (green, red, blue); `None` when the
/// colour was not seen.
pub type Seen = [Option<Sighting>; 3];

/// Standard error of the centroid of a part that shows a whole disc,
/// pixels; a smaller part's grows as the square root of its share (the
/// nearer sphere's glow tints its edge there).
pub const PART_SIGMA_PX: f64 = 0.4;
/// A part this small a share of its disc counts as this share.
const LEAST_SHARE: f64 = 0.05;
/// Iterations at most.
const ITERATIONS: usize = 30;
/// Steps of the numerical derivatives: radians, millimetres.
const STEP_RAD: f64 = 1e-6;
const STEP_MM: f64 = 1e-4;

/// The fitted pose and how well it explains the images.
#[derive(Debug, Clone, PartialEq)]
pub struct Fitted {
    /// `p_rig = rotation * p_model + translation`.
    pub rotation: UnitQuaternion<f64>,
    pub translation: Vector3<f64>,
    /// RMS misfit of the sightings, pixels (per sighting: the distance),
    /// per camera (0 for a camera that saw none).
    pub camera_rms_px: Vec<f64>,
    /// The same per coordinate in standard errors (about 1 when the fit
    /// explains the images).
    pub camera_rms_sigmas: Vec<f64>,
    /// RMS misfit over every camera, pixels.
    pub rms_px: f64,
    /// Largest standard error of the orientation, degrees, and of the
    /// position, millimetres.
    pub sigma_deg: f64,
    pub sigma_mm: f64,
    /// Per camera and sphere: the share of the sphere's disc the pose
    /// leaves in view (0 when hidden, behind the camera or out of it).
    pub shows: Vec<[f64; 3]>,
}

/// One camera's discs of the beacon at a pose, nearest first drawn last.
fn discs(
    model: &[Vector3<f64>; 3],
    radius_mm: f64,
    cam: &FitCamera,
    q: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
) -> [Option<(Disc, f64)>; 3] {
    std::array::from_fn(|s| {
        let pc = cam.r * (q * model[s] + t) + cam.t;
        let d = pc.norm();
        if pc.z <= radius_mm || d <= radius_mm {
            return None;
        }
        let p = cam.k * pc;
        // The silhouette's half-angle is asin(R / d); its tangent gives
        // the radius on the focal plane.
        let r_eff = radius_mm * d / (d * d - radius_mm * radius_mm).sqrt();
        Some((
            Disc {
                c: [p.x / p.z, p.y / p.z],
                r: cam.k[(0, 0)] * r_eff / pc.z,
            },
            d,
        ))
    })
}

/// What sphere `s` shows in one camera: the centroid of its part in view,
/// its share of the disc, and the disc; `None` when behind the camera.
fn in_view(discs: &[Option<(Disc, f64)>; 3], s: usize) -> Option<([f64; 2], f64, Disc)> {
    let (disc, d) = discs[s]?;
    let nearer: Vec<Disc> = discs
        .iter()
        .flatten()
        .filter(|(_, e)| *e < d)
        .map(|(o, _)| *o)
        .collect();
    let m = visible(disc, &nearer);
    let full = std::f64::consts::PI * disc.r * disc.r;
    Some((m.centroid, m.area / full, disc))
}

/// [`in_view`] of every sphere.
fn shown(discs: &[Option<(Disc, f64)>; 3]) -> [Option<([f64; 2], f64, Disc)>; 3] {
    std::array::from_fn(|s| in_view(discs, s))
}

/// One camera's residuals (2 per sighting), in pixels and in standard
/// errors, from its `discs`; `None` when a seen sphere lands behind it. A
/// placed centre needs only its disc; what is left in view of a disc is
/// worked out for the parts alone.
fn camera_residuals(discs: &[Option<(Disc, f64)>; 3], seen: &Seen) -> Option<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for (s, sighting) in seen.iter().enumerate() {
        let Some(sighting) = sighting else {
            continue;
        };
        let (at, px, sigma) = match *sighting {
            Sighting::Centre { px, sigma_px } => (discs[s]?.0.c, px, sigma_px),
            Sighting::Part { px, area_px } => {
                let (centroid, share, disc) = in_view(discs, s)?;
                // A hidden sphere that was seen: pulled toward showing.
                let at = if share > 0.0 { centroid } else { disc.c };
                let full = std::f64::consts::PI * disc.r * disc.r;
                let sigma = PART_SIGMA_PX / (area_px / full).clamp(LEAST_SHARE, 1.0).sqrt();
                (at, px, sigma)
            }
        };
        for k in 0..2 {
            let e = at[k] - px[k];
            out.push((e, e / sigma));
        }
    }
    Some(out)
}

/// Every camera's residuals, in camera order (see [`camera_residuals`]).
fn residuals(
    model: &[Vector3<f64>; 3],
    radius_mm: f64,
    cams: &[FitCamera],
    seen: &[Seen],
    q: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
) -> Option<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    for (cam, seen) in cams.iter().zip(seen) {
        out.extend(camera_residuals(&discs(model, radius_mm, cam, q, t), seen)?);
    }
    Some(out)
}

/// The weighted residuals alone.
fn weighted(r: Option<Vec<(f64, f64)>>) -> Option<Vec<f64>> {
    r.map(|r| r.into_iter().map(|(_, w)| w).collect())
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|e| e * e).sum()
}

/// Fits the beacon (`model`, spheres of `radius_mm`) to what `cams` saw
/// (`seen`, one per camera), from `start`. Needs four seen parts at least;
/// `None` with fewer, or when a seen sphere lands behind its camera.
pub fn fit(
    model: &[Vector3<f64>; 3],
    radius_mm: f64,
    cams: &[FitCamera],
    seen: &[Seen],
    start: (UnitQuaternion<f64>, Vector3<f64>),
) -> Option<Fitted> {
    let parts = seen.iter().flatten().flatten().count();
    if parts < 4 || cams.len() != seen.len() {
        return None;
    }
    let res = |q: &UnitQuaternion<f64>, t: &Vector3<f64>| {
        weighted(residuals(model, radius_mm, cams, seen, q, t))
    };
    let normal = |(q, t): &Pose| {
        let r = res(q, t)?;
        let j = jacobian(&res, q, t, r.len())?;
        let mut jtj = Matrix6::zeros();
        let mut jtr = Vector6::zeros();
        for (row, e) in j.iter().zip(&r) {
            jtj += row * row.transpose();
            jtr += row * *e;
        }
        Some((jtj, jtr))
    };
    let end = lm::minimise(
        start,
        ITERATIONS,
        |(q, t)| res(q, t).map(|r| cost(&r)),
        normal,
    )?;
    let ((q, t), jtj) = (end.pose, end.jtj);
    Some(summary(model, radius_mm, cams, seen, q, t, &jtj))
}

/// The derivatives of the residuals by the six pose parameters, one row
/// per residual (central differences).
fn jacobian(
    res: &impl Fn(&UnitQuaternion<f64>, &Vector3<f64>) -> Option<Vec<f64>>,
    q: &UnitQuaternion<f64>,
    t: &Vector3<f64>,
    n: usize,
) -> Option<Vec<Vector6<f64>>> {
    let mut rows = vec![Vector6::zeros(); n];
    for k in 0..6 {
        let h = if k < 3 { STEP_RAD } else { STEP_MM };
        let mut x = Vector6::zeros();
        x[k] = h;
        let (qa, ta) = moved(&(*q, *t), &x);
        let (qb, tb) = moved(&(*q, *t), &-x);
        let (a, b) = (res(&qa, &ta)?, res(&qb, &tb)?);
        if a.len() != n || b.len() != n {
            return None;
        }
        for i in 0..n {
            rows[i][k] = (a[i] - b[i]) / (2.0 * h);
        }
    }
    Some(rows)
}

/// The fit's figures at its end.
fn summary(
    model: &[Vector3<f64>; 3],
    radius_mm: f64,
    cams: &[FitCamera],
    seen: &[Seen],
    q: UnitQuaternion<f64>,
    t: Vector3<f64>,
    jtj: &Matrix6<f64>,
) -> Fitted {
    let mut camera_rms_px = Vec::new();
    let mut camera_rms_sigmas = Vec::new();
    let mut shows = Vec::new();
    let (mut sum, mut count) = (0.0, 0usize);
    for (cam, seen) in cams.iter().zip(seen) {
        let discs = discs(model, radius_mm, cam, &q, &t);
        let r = camera_residuals(&discs, seen).unwrap_or_default();
        let rms = |f: &dyn Fn(&(f64, f64)) -> f64| {
            if r.is_empty() {
                0.0
            } else {
                (2.0 * r.iter().map(|e| f(e).powi(2)).sum::<f64>() / r.len() as f64).sqrt()
            }
        };
        camera_rms_px.push(rms(&|e| e.0));
        camera_rms_sigmas.push(rms(&|e| e.1) / std::f64::consts::SQRT_2);
        sum += r.iter().map(|e| e.0 * e.0).sum::<f64>();
        count += r.len() / 2;
        shows.push(shown(&discs).map(|s| s.map_or(0.0, |(_, share, _)| share)));
    }
    let (sigma_deg, sigma_mm) = match jtj.try_inverse() {
        Some(cov) => {
            let worst = |m: Matrix3<f64>| {
                SymmetricEigen::new(m)
                    .eigenvalues
                    .iter()
                    .fold(0.0f64, |a, &b| a.max(b))
                    .sqrt()
            };
            (
                worst(cov.fixed_view::<3, 3>(0, 0).into_owned()).to_degrees(),
                worst(cov.fixed_view::<3, 3>(3, 3).into_owned()),
            )
        }
        None => (f64::INFINITY, f64::INFINITY),
    };
    Fitted {
        rotation: q,
        translation: t,
        camera_rms_px,
        camera_rms_sigmas,
        rms_px: if count == 0 {
            0.0
        } else {
            (sum / count as f64).sqrt()
        },
        sigma_deg,
        sigma_mm,
        shows,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pose::BeaconGeometry;

    const RADIUS: f64 = 10.0;

    fn model() -> [Vector3<f64>; 3] {
        BeaconGeometry::default().model()
    }

    /// Two cameras 600 mm from the origin, at right angles to each other.
    fn cams() -> Vec<FitCamera> {
        let k = Matrix3::new(1400.0, 0.0, 960.0, 0.0, 1400.0, 540.0, 0.0, 0.0, 1.0);
        [[600.0, 0.0, 80.0], [0.0, 600.0, 80.0]]
            .iter()
            .map(|&[x, y, z]| {
                let eye = Vector3::new(x, y, z);
                let r = *nalgebra::Rotation3::look_at_lh(&(-eye), &Vector3::z()).matrix();
                FitCamera {
                    k,
                    r,
                    t: -(r * eye),
                }
            })
            .collect()
    }

    /// What the cameras would see of the beacon at `(q, t)`: the centre of
    /// every sphere in full view, only the part in view of one partly
    /// hidden, nothing of one hidden.
    fn sightings(cams: &[FitCamera], q: &UnitQuaternion<f64>, t: &Vector3<f64>) -> Vec<Seen> {
        cams.iter()
            .map(|cam| {
                let shows = shown(&discs(&model(), RADIUS, cam, q, t));
                shows.map(|s| {
                    let (centroid, share, disc) = s?;
                    if share >= 0.999 {
                        Some(Sighting::Centre {
                            px: disc.c,
                            sigma_px: 0.1,
                        })
                    } else if share > 0.02 {
                        Some(Sighting::Part {
                            px: centroid,
                            area_px: share * std::f64::consts::PI * disc.r * disc.r,
                        })
                    } else {
                        None
                    }
                })
            })
            .collect()
    }

    #[test]
    fn the_images_of_a_pose_give_it_back_from_a_rough_start() {
        let q = UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9);
        let t = Vector3::new(5.0, -10.0, 20.0);
        let cams = cams();
        let seen = sightings(&cams, &q, &t);
        let start = (
            UnitQuaternion::from_euler_angles(0.25, -0.15, 0.95),
            t + Vector3::new(2.0, -1.5, 3.0),
        );
        let fit = fit(&model(), RADIUS, &cams, &seen, start).unwrap();
        assert!(fit.rotation.angle_to(&q).to_degrees() < 1e-4, "{fit:?}");
        assert!((fit.translation - t).norm() < 1e-3, "{fit:?}");
        assert!(fit.rms_px < 1e-3 && fit.sigma_deg < 1.0, "{fit:?}");
    }

    #[test]
    fn a_sphere_mostly_behind_another_is_fitted_from_the_part_that_shows() {
        // Turned so that, seen from the first camera, one sphere is mostly
        // behind another: what shows of it still fixes the pose.
        let cams = cams();
        let t = Vector3::new(0.0, 0.0, 0.0);
        let mut found = None;
        'search: for a in 0..36 {
            for b in 0..36 {
                let q = UnitQuaternion::from_euler_angles(
                    (a as f64 * 10.0).to_radians(),
                    (b as f64 * 10.0).to_radians(),
                    0.3,
                );
                let seen = sightings(&cams, &q, &t);
                let shows = shown(&discs(&model(), RADIUS, &cams[0], &q, &t));
                for (s, shows) in shows.iter().enumerate() {
                    let share = shows.map_or(1.0, |v| v.1);
                    if share > 0.1 && share < 0.5 {
                        found = Some((q, seen, s));
                        break 'search;
                    }
                }
            }
        }
        let (q, seen, s) = found.expect("a pose with a sphere partly behind another");
        let start = (
            UnitQuaternion::from_euler_angles(0.02, -0.03, 0.01) * q,
            t + Vector3::new(1.0, 1.0, -1.0),
        );
        let fit = fit(&model(), RADIUS, &cams, &seen, start).unwrap();
        assert!(fit.rotation.angle_to(&q).to_degrees() < 1e-3, "{fit:?}");
        assert!(fit.shows[0][s] > 0.1 && fit.shows[0][s] < 0.5, "{fit:?}");
    }

    #[test]
    fn a_camera_moved_since_its_calibration_shows_in_its_misfit() {
        let q = UnitQuaternion::from_euler_angles(0.5, 0.1, -0.4);
        let t = Vector3::new(-8.0, 4.0, 10.0);
        let cams = cams();
        let seen = sightings(&cams, &q, &t);
        // The second camera turned by half a degree after calibration.
        let mut moved = cams.clone();
        let turn = nalgebra::Rotation3::from_euler_angles(0.0, 0.5f64.to_radians(), 0.0);
        moved[1].r = turn.matrix() * moved[1].r;
        moved[1].t = turn.matrix() * moved[1].t;
        let seen_moved = sightings(&moved, &q, &t);
        let mixed = vec![seen[0], seen_moved[1]];
        let fit = fit(&model(), RADIUS, &cams, &mixed, (q, t)).unwrap();
        assert!(fit.camera_rms_sigmas.iter().any(|s| *s > 3.0), "{fit:?}");
        assert!(fit.rms_px > 0.5, "{fit:?}");
    }

    #[test]
    fn too_little_seen_gives_none() {
        let q = UnitQuaternion::identity();
        let t = Vector3::zeros();
        let cams = cams();
        let mut seen = sightings(&cams, &q, &t);
        seen[1] = [None; 3];
        seen[0][2] = None;
        assert!(fit(&model(), RADIUS, &cams, &seen, (q, t)).is_none());
    }
}
