//! A sphere seen by one camera only, recovered from the rigid beacon.
//!
//! With the other two spheres triangulated, the beacon can only turn about
//! the axis through their centres; the one camera's pixel of the third
//! sphere fixes that turn. The model's two known spheres are aligned with
//! the two centres, the rotation about their axis swept (every
//! [`SWEEP_STEP_DEG`]) and the third sphere projected into the camera that
//! saw it; every local minimum of that pixel error starts a rigid fit on
//! all the pixels ([`crate::rigid::refine`]), kept when it passes the
//! reprojection gate.
//!
//! The ray through the pixel may meet the circle the third sphere can lie
//! on twice (when that camera sees the circle nearly edge-on), so two poses
//! can fit equally well. The cameras that
//! did not detect the sphere tell them apart: there it must be hidden, its
//! projection inside or touching the image of a sphere that camera did
//! detect and that is nearer to it (or out of the image, or behind the
//! camera). A pose whose sphere would be in plain view is rejected; two
//! poses left that turn the beacon differently are ambiguous.

use nalgebra::{Unit, UnitQuaternion, Vector3};

use super::{Cam, PoseSolver, Seen, SPHERES};
use crate::rigid::{self, Observation, RigidPose};
use crate::triangulate::View;

/// Step of the sweep about the axis through the two known centres, degrees.
pub const SWEEP_STEP_DEG: f64 = 5.0;
/// Fits that turn the beacon by less than this are one pose, degrees.
pub const SAME_POSE_DEG: f64 = 2.0;
/// A hidden sphere's image may lie this far from an occluder's: its centre
/// within this many projected radii (the mean of the two) of the
/// occluder's centre. Inside the occluder's image is 1, touching 2; a
/// sphere that another overlaps by less than about half is still detected.
pub const OCCLUSION_REACH: f64 = 1.5;
/// Most pixel candidates of the lone sphere tried.
const MAX_CANDIDATES: usize = 8;

/// The sphere that one camera alone saw.
struct Lone<'a> {
    /// Its index (green, red, blue).
    pub sphere: usize,
    /// The camera that saw it, with its candidates.
    pub seen: &'a Seen<'a>,
    /// The cameras that did not detect it, each with the spheres it did
    /// detect.
    pub hidden_in: Vec<(&'a str, &'a Cam, [bool; 3])>,
}

/// What the recovery found.
enum Recovery {
    /// One pose fits the pixels and hides the sphere where it was missed.
    Pose(RigidPose),
    /// Two poses turned apart do.
    Ambiguous,
    /// No pose fits the pixels.
    NoFit,
    /// Every pose that fits would show the sphere in plain view in this
    /// camera.
    InView(String),
}

/// What the recovery needs of the beacon and the gates.
struct Setup<'a> {
    pub model: &'a [Vector3<f64>; 3],
    pub sphere_radius_mm: f64,
    pub gate_px: f64,
}

impl PoseSolver {
    /// The pose when sphere `s`, seen by one camera only, is the one
    /// problem (its reason `why`): from the other two spheres' `centres`
    /// and `observations`. Otherwise the reason, completed.
    pub(super) fn recover_lone(
        &self,
        s: usize,
        seen: &[Vec<Seen>; 3],
        missing: &[Vec<&str>; 3],
        centres: [Option<Vector3<f64>>; 3],
        observations: &[Observation],
        why: &str,
    ) -> Result<RigidPose, String> {
        let (Some(one), [_]) = (seen[s].first(), seen[s].as_slice()) else {
            return Err(why.to_string());
        };
        let hidden_in = missing[s]
            .iter()
            .filter_map(|name| {
                let (_, cam) = self.cams.iter().find(|(n, _)| n == name)?;
                let detected = [0, 1, 2].map(|d| seen[d].iter().any(|v| v.cam == *name));
                Some((*name, cam, detected))
            })
            .collect();
        let model = self.beacon.model();
        let setup = Setup {
            model: &model,
            sphere_radius_mm: self.beacon.sphere_radius_mm,
            gate_px: self.gates.reprojection_px,
        };
        let lone = Lone {
            sphere: s,
            seen: one,
            hidden_in,
        };
        let known = centres.map(|c| c.unwrap_or_default());
        match recover(&setup, &known, observations, &lone) {
            Recovery::Pose(fit) => Ok(fit),
            Recovery::Ambiguous => Err(format!(
                "{}: seen by {} only, two poses fit (ambiguous)",
                SPHERES[s], one.cam
            )),
            Recovery::NoFit => Err(format!("{why}, and no pose of the beacon fits its pixel")),
            Recovery::InView(cam) => Err(format!(
                "{why}, where every fitting pose would show it to {cam}"
            )),
        }
    }
}

/// Recovers the pose from the two triangulated `centres` (the lone sphere's
/// entry is ignored), the `known` observations (every blob of those two
/// spheres) and the lone sphere's view.
fn recover(
    setup: &Setup,
    centres: &[Vector3<f64>; 3],
    known: &[Observation],
    lone: &Lone,
) -> Recovery {
    let h = lone.sphere;
    let [a, b] = others(h);
    let model = setup.model;
    let mid_m = (model[a] + model[b]) / 2.0;
    let mid_p = (centres[a] + centres[b]) / 2.0;
    let Some(axis) = Unit::try_new(centres[b] - centres[a], 1e-9) else {
        return Recovery::NoFit;
    };
    let base = align(&(model[b] - model[a]), &axis);
    let cam = lone.seen.view;
    let mut fits: Vec<RigidPose> = Vec::new();
    for (px, sigma) in lone
        .seen
        .candidates
        .iter()
        .zip(&lone.seen.sigmas)
        .take(MAX_CANDIDATES)
    {
        let view = View {
            k: cam.k,
            r: cam.r,
            t: cam.t,
            px: *px,
            sigma_px: *sigma,
        };
        let pose_at = |deg: f64| {
            let q = UnitQuaternion::from_axis_angle(&axis, deg.to_radians()) * base;
            (q, mid_p - q * mid_m)
        };
        let steps = (360.0 / SWEEP_STEP_DEG).round() as usize;
        let err: Vec<f64> = (0..steps)
            .map(|i| {
                let (q, t) = pose_at(i as f64 * SWEEP_STEP_DEG);
                view.project(&(q * model[h] + t))
                    .map_or(f64::INFINITY, |p| (p.x - px[0]).hypot(p.y - px[1]))
            })
            .collect();
        let mut obs = known.to_vec();
        obs.push(Observation { sphere: h, view });
        for i in local_minima(&err) {
            let start = pose_at(i as f64 * SWEEP_STEP_DEG);
            if let Some(fit) =
                rigid::refine(model, &obs, start).filter(|f| f.rms_px <= setup.gate_px)
            {
                fits.push(fit);
            }
        }
    }
    // One pose per orientation, the best fitting kept.
    fits.sort_by(|x, y| x.rms_px.total_cmp(&y.rms_px));
    let mut distinct: Vec<RigidPose> = Vec::new();
    for f in fits {
        if distinct
            .iter()
            .all(|d| d.rotation.angle_to(&f.rotation).to_degrees() > SAME_POSE_DEG)
        {
            distinct.push(f);
        }
    }
    if distinct.is_empty() {
        return Recovery::NoFit;
    }
    let mut in_view = String::new();
    let mut kept: Vec<RigidPose> = Vec::new();
    for f in distinct {
        match lone
            .hidden_in
            .iter()
            .find(|(_, c, detected)| !hidden(setup, &f, h, c, detected))
        {
            Some((name, _, _)) => in_view = name.to_string(),
            None => kept.push(f),
        }
    }
    match kept.as_slice() {
        [] => Recovery::InView(in_view),
        [one] => Recovery::Pose(one.clone()),
        [_, _, ..] => Recovery::Ambiguous,
    }
}

/// The two spheres other than `h`, in order.
fn others(h: usize) -> [usize; 2] {
    match h {
        0 => [1, 2],
        1 => [0, 2],
        _ => [0, 1],
    }
}

/// A rotation carrying direction `from` onto `to`.
pub(super) fn align(from: &Vector3<f64>, to: &Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(from, to).unwrap_or_else(|| {
        // Opposite: half a turn about any axis at right angles to them.
        let any = if from.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let perp = Unit::new_normalize(from.cross(&any));
        UnitQuaternion::from_axis_angle(&perp, std::f64::consts::PI)
    })
}

/// The indices of the local minima of a cyclic sequence (finite ones; a
/// plateau counts once).
fn local_minima(err: &[f64]) -> Vec<usize> {
    let n = err.len();
    (0..n)
        .filter(|&i| {
            let (prev, next) = (err[(i + n - 1) % n], err[(i + 1) % n]);
            err[i].is_finite() && err[i] < prev && err[i] <= next
        })
        .collect()
}

/// Whether pose `f` hides sphere `h` from `cam`, which detected the
/// spheres marked in `detected`: behind the camera, out of its image, or
/// within reach of a detected sphere nearer to it.
fn hidden(setup: &Setup, f: &RigidPose, h: usize, cam: &Cam, detected: &[bool; 3]) -> bool {
    let in_cam = |s: usize| cam.r * (f.rotation * setup.model[s] + f.translation) + cam.t;
    let image = |c: &Vector3<f64>| {
        let p = cam.k * (c / c.z);
        let r = cam.k[(0, 0)] * setup.sphere_radius_mm / c.z;
        (p.x, p.y, r)
    };
    let ch = in_cam(h);
    if ch.z <= setup.sphere_radius_mm {
        return true;
    }
    let (u, v, r) = image(&ch);
    let (w, ht) = (
        f64::from(cam.cal.image_width),
        f64::from(cam.cal.image_height),
    );
    if u < -r || v < -r || u > w + r || v > ht + r {
        return true;
    }
    (0..3).filter(|&s| s != h && detected[s]).any(|s| {
        let cs = in_cam(s);
        if cs.z <= 1e-9 || cs.norm() >= ch.norm() {
            return false;
        }
        let (us, vs, rs) = image(&cs);
        (u - us).hypot(v - vs) <= OCCLUSION_REACH * (r + rs) / 2.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn minima_of_a_cyclic_sequence() {
        assert_eq!(local_minima(&[3.0, 1.0, 2.0, 5.0, 0.5, 4.0]), vec![1, 4]);
        // Across the wrap, and a plateau counted once.
        assert_eq!(local_minima(&[0.0, 1.0, 2.0, 1.0]), vec![0]);
        assert_eq!(local_minima(&[2.0, 1.0, 1.0, 3.0]), vec![1]);
        assert_eq!(local_minima(&[f64::INFINITY; 3]), Vec::<usize>::new());
    }

    #[test]
    fn align_carries_a_direction_even_onto_its_opposite() {
        let from = Vector3::new(1.0, 2.0, -0.5);
        for to in [Vector3::new(0.3, -1.0, 2.0), -from] {
            let q = align(&from, &Unit::new_normalize(to));
            assert!((q * from.normalize() - to.normalize()).norm() < 1e-9);
        }
    }
}
