//! The pose from the model fit ([`crate::model_fit`]) on what every camera
//! showed of each colour, started from the blob path's pose, from the
//! triangulated centroids of what shows, and, with two spheres placed,
//! from turns of the beacon about the line through them. The best fit is
//! kept; it is valid only when it explains every camera's images (the
//! misfit gate, naming the camera), fixes the pose closely enough (the
//! standard errors' gates), leaves no sphere a camera missed in plain view,
//! and no other fit as good turns the beacon differently.

use nalgebra::{Unit, UnitQuaternion, Vector3};
use paul_common::msg::BeaconPose;

use super::recover::align;
use super::{centre_sigma_px, PoseSolver, SPHERES};
use crate::kabsch;
use crate::matcher::FrameSet;
use crate::model_fit::{self, FitCamera, Fitted, Seen, Sighting};
use crate::triangulate::{triangulate, View};
use crate::undistort::undistort_pixels;

/// Turns of the beacon about the line through two placed spheres tried as
/// starts, degrees apart.
const TURN_STEP_DEG: f64 = 30.0;
/// Fits that turn the beacon by less than this are one pose, degrees.
const SAME_POSE_DEG: f64 = 2.0;
/// A rival fit within this factor of the best's misfit (or of this many
/// pixels) is as good.
const RIVAL_FACTOR: f64 = 1.5;
const RIVAL_FLOOR_PX: f64 = 0.1;
/// A sphere a camera did not see may show this share of its disc there
/// (what the camera's detector leaves out at the edge of another's image).
const UNSEEN_SHARE: f64 = 0.25;

/// A pose to start the fit from.
type Start = (UnitQuaternion<f64>, Vector3<f64>);

/// What the model fit made of a frame set.
pub(super) enum Refit {
    /// No camera said what it saw ([`paul_common::msg::CameraBlobs::parts`]):
    /// the blob path's pose stands.
    NoParts,
    /// The fitted pose, with the reasons against it (none: valid).
    Pose(Fitted, Vec<String>),
    /// No start led to a fit.
    NoFit(String),
}

impl PoseSolver {
    /// The model fit of `set`, `blob` the blob path's pose of it.
    pub(super) fn refit(&self, set: &FrameSet, blob: &BeaconPose) -> Refit {
        let mut cams = Vec::new();
        let mut seen: Vec<Seen> = Vec::new();
        let mut any = false;
        for (name, cam) in &self.cams {
            let frame = set.frame(name);
            let mut parts: Seen = [None; 3];
            if let Some(frame) = frame {
                // Per sphere, its placed centre (with its standard error)
                // or else what shows of it: the raw pixels, undistorted
                // below in one call.
                let mut chosen: Vec<(usize, [f64; 2], Result<f64, f64>)> = Vec::new();
                for (s, key) in SPHERES.iter().enumerate() {
                    let blob = frame
                        .blobs
                        .iter()
                        .find(|b| b.color == *key && b.u.is_finite() && b.v.is_finite());
                    let part = frame.parts.iter().find(|p| {
                        p.color == *key && p.u.is_finite() && p.v.is_finite() && p.area_px > 0.0
                    });
                    // A blob placed twice is the blob path's ambiguity: only
                    // what shows of the colour then.
                    let once = frame.blobs.iter().filter(|b| b.color == *key).count() == 1;
                    match (blob.filter(|_| once), part) {
                        (Some(b), _) => chosen.push((s, [b.u, b.v], Ok(centre_sigma_px(b.score)))),
                        (None, Some(p)) => chosen.push((s, [p.u, p.v], Err(p.area_px))),
                        (None, None) => {}
                    }
                    any |= part.is_some();
                }
                let raw: Vec<[f64; 2]> = chosen.iter().map(|c| c.1).collect();
                if let Ok(px) = undistort_pixels(&cam.cal, &raw) {
                    for ((s, _, kind), px) in chosen.into_iter().zip(px) {
                        parts[s] = Some(match kind {
                            Ok(sigma_px) => Sighting::Centre { px, sigma_px },
                            Err(area_px) => Sighting::Part { px, area_px },
                        });
                    }
                }
            }
            cams.push(FitCamera {
                k: cam.k,
                r: cam.r,
                t: cam.t,
            });
            seen.push(parts);
        }
        if !any {
            return Refit::NoParts;
        }
        let model = self.beacon.model();
        let radius = self.beacon.sphere_radius_mm;
        let (first, turns) = self.starts(blob, &cams, &seen);
        let run = |starts: Vec<Start>| -> Vec<Fitted> {
            starts
                .into_iter()
                .filter_map(|start| model_fit::fit(&model, radius, &cams, &seen, start))
                .collect()
        };
        let mut fits = run(first);
        fits.sort_by(|a, b| a.rms_px.total_cmp(&b.rms_px));
        let mut reasons = fits.first().map(|f| self.gate(f, &seen));
        // Every sphere placed by every camera and the fit standing: the
        // pose is fixed, no turn needs trying.
        let placed_everywhere = seen
            .iter()
            .flatten()
            .all(|s| matches!(s, Some(Sighting::Centre { .. })));
        if !(placed_everywhere && reasons.as_ref().is_some_and(Vec::is_empty)) {
            fits.extend(run(turns));
            fits.sort_by(|a, b| a.rms_px.total_cmp(&b.rms_px));
            reasons = fits.first().map(|f| self.gate(f, &seen));
        }
        let (Some(best), Some(mut reasons)) = (fits.first().cloned(), reasons) else {
            return Refit::NoFit(format!(
                "beacon: too little of it seen to fit ({} parts of spheres in all cameras)",
                seen.iter().flatten().flatten().count()
            ));
        };
        if reasons.is_empty() {
            let rival = fits[1..].iter().find(|f| {
                f.rms_px <= RIVAL_FACTOR * best.rms_px.max(RIVAL_FLOOR_PX)
                    && self.gate(f, &seen).is_empty()
                    && f.rotation.angle_to(&best.rotation).to_degrees() > SAME_POSE_DEG
            });
            if let Some(r) = rival {
                reasons.push(format!(
                    "beacon: ambiguous: two poses {:.0}° apart fit the images alike",
                    r.rotation.angle_to(&best.rotation).to_degrees()
                ));
            }
        }
        Refit::Pose(best, reasons)
    }

    /// Why a fit does not stand (empty: it does).
    fn gate(&self, fit: &Fitted, seen: &[Seen]) -> Vec<String> {
        let mut reasons = Vec::new();
        let g = &self.gates;
        for (((name, _), px), sigmas) in self
            .cams
            .iter()
            .zip(&fit.camera_rms_px)
            .zip(&fit.camera_rms_sigmas)
        {
            if *px > g.fit_px || *sigmas > g.fit_sigmas {
                reasons.push(format!(
                    "{name}: the beacon's discs miss what it sees by {px:.2} px RMS, {sigmas:.1} standard errors (gates {:.2} px, {:.1}): a sphere mis-detected, or the camera moved since its calibration",
                    g.fit_px, g.fit_sigmas
                ));
            }
        }
        for (((name, _), shows), seen) in self.cams.iter().zip(&fit.shows).zip(seen) {
            for (s, key) in SPHERES.iter().enumerate() {
                if seen[s].is_none() && shows[s] > UNSEEN_SHARE {
                    reasons.push(format!(
                        "{key}: {:.0} % of it would show in {name}, which does not see it",
                        100.0 * shows[s]
                    ));
                }
            }
        }
        if fit.sigma_deg > g.fit_sigma_deg || fit.sigma_mm > g.fit_sigma_mm {
            reasons.push(format!(
                "beacon: too little of it shows to fix the pose (±{:.2}° and ±{:.2} mm, gates {:.2}° and {:.2} mm)",
                fit.sigma_deg, fit.sigma_mm, g.fit_sigma_deg, g.fit_sigma_mm
            ));
        }
        reasons
    }

    /// Where the fit starts: first the blob path's pose and the beacon
    /// fitted to the triangulated centroids of what shows; then turns about
    /// the line through two of them.
    fn starts(
        &self,
        blob: &BeaconPose,
        cams: &[FitCamera],
        seen: &[Seen],
    ) -> (Vec<Start>, Vec<Start>) {
        let mut out = Vec::new();
        let s = &blob.spheres_mm;
        let placed = [s.green, s.red, s.blue]
            .iter()
            .all(|p| p.iter().all(|x| x.is_finite()) && p.iter().any(|x| *x != 0.0));
        if placed {
            let q = paul_common::geometry::quat_from_wxyz(blob.quaternion_wxyz);
            out.push((q, Vector3::from(blob.position_mm)));
        }
        let model = self.beacon.model();
        let centres: [Option<Vector3<f64>>; 3] = std::array::from_fn(|s| {
            let views: Vec<View> = cams
                .iter()
                .zip(seen)
                .filter_map(|(c, seen)| {
                    seen[s].map(|sighting| View {
                        k: c.k,
                        r: c.r,
                        t: c.t,
                        px: match sighting {
                            Sighting::Centre { px, .. } | Sighting::Part { px, .. } => px,
                        },
                        sigma_px: 1.0,
                    })
                })
                .collect();
            triangulate(&views).map(|t| t.point)
        });
        if let [Some(g), Some(r), Some(b)] = centres {
            if let Some(fit) = kabsch::fit(&model, &[g, r, b]) {
                out.push((fit.rotation, fit.translation));
            }
        }
        let mut turns = Vec::new();
        // Two placed spheres: the beacon turned about the line through them.
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            let (Some(a), Some(b)) = (centres[i], centres[j]) else {
                continue;
            };
            let axis = Unit::new_normalize(b - a);
            let base = align(&(model[j] - model[i]), &axis);
            let steps = (360.0 / TURN_STEP_DEG) as usize;
            for k in 0..steps {
                let turn =
                    UnitQuaternion::from_axis_angle(&axis, (k as f64 * TURN_STEP_DEG).to_radians());
                let q = turn * base;
                // Keep sphere i where it was placed.
                let t = a - q * model[i];
                turns.push((q, t));
            }
        }
        (out, turns)
    }
}
