//! One matched frame set to one `BeaconPose`: undistort every camera's
//! blobs, triangulate each sphere over the cameras that saw it (trying every
//! combination when a camera saw several candidates of one colour), gate on
//! the reprojection error, fit the beacon's known geometry (Kabsch) for the
//! orientation and check the fit, then refine the rigid beacon on the pixels
//! of every view ([`crate::rigid`]), each blob weighed by how surely its
//! score says it was placed. An invalid pose says why, naming the
//! camera and the sphere.

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use paul_common::geometry::{euler_zyx_deg, quat_wxyz};
use paul_common::msg::{BeaconPose, Blob, Spheres};

use crate::kabsch;
use crate::matcher::FrameSet;
use crate::rigid::{self, Observation};
use crate::triangulate::{triangulate, Triangulated, View};
use crate::undistort::undistort_pixels;
use paul_common::calibration::{CalibError, Calibration, CameraCalibration};

/// The sphere keys, in DESIGN §11's order.
pub const SPHERES: [&str; 3] = ["green", "red", "blue"];

/// Most candidate combinations tried for one sphere.
const MAX_COMBINATIONS: usize = 64;

/// A blob's centre error grows by this many pixels per unit of score below
/// [`CLEAN_SCORE`] ([`centre_sigma_px`]).
const CENTRE_SIGMA_SLOPE_PX: f64 = 0.8;
/// The score of a blob as round and free as the spheres' images get.
const CLEAN_SCORE: f64 = 0.9;
/// Bounds of a blob centre's standard error, px.
const MIN_CENTRE_SIGMA_PX: f64 = 0.05;
const MAX_CENTRE_SIGMA_PX: f64 = 2.0;

/// Radius of the beacon's LED spheres, mm (the simulator's
/// `SPHERE_RADIUS_MM`, the paper's 20 mm balls).
pub const DEFAULT_SPHERE_RADIUS_MM: f64 = 10.0;

/// The beacon's geometry in its own frame (geometry.rs's convention: origin
/// at green, x toward red, blue in the x-y plane on +y).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeaconGeometry {
    /// Distance of red and blue from green, mm (at right angles).
    pub sphere_offset_mm: f64,
    /// Radius of each sphere, mm (to tell where one hides another).
    pub sphere_radius_mm: f64,
}

impl Default for BeaconGeometry {
    fn default() -> Self {
        BeaconGeometry {
            sphere_offset_mm: 25.0,
            sphere_radius_mm: DEFAULT_SPHERE_RADIUS_MM,
        }
    }
}

impl BeaconGeometry {
    /// Model points of green, red, blue.
    pub fn model(&self) -> [Vector3<f64>; 3] {
        let s = self.sphere_offset_mm;
        [
            Vector3::zeros(),
            Vector3::new(s, 0.0, 0.0),
            Vector3::new(0.0, s, 0.0),
        ]
    }
}

/// Gates of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gates {
    /// Largest RMS reprojection error of one sphere, px.
    pub reprojection_px: f64,
    /// Largest RMS misfit of the beacon geometry to the three centres, mm.
    pub geometry_mm: f64,
    /// Two fitting candidates farther apart than this are ambiguous, mm.
    pub ambiguity_mm: f64,
    /// Largest RMS misfit of the model fit in one camera, px, and in the
    /// sightings' standard errors.
    pub fit_px: f64,
    pub fit_sigmas: f64,
    /// Largest standard errors of the model fit's orientation, degrees,
    /// and position, mm: a pose that too little of the beacon fixes is
    /// not reported.
    pub fit_sigma_deg: f64,
    pub fit_sigma_mm: f64,
}

impl Default for Gates {
    fn default() -> Self {
        Gates {
            reprojection_px: 2.0,
            geometry_mm: 3.0,
            ambiguity_mm: 10.0,
            fit_px: 1.0,
            fit_sigmas: 3.0,
            fit_sigma_deg: 1.5,
            fit_sigma_mm: 0.5,
        }
    }
}

/// One calibrated camera, ready to triangulate.
#[derive(Debug, Clone)]
struct Cam {
    cal: CameraCalibration,
    k: Matrix3<f64>,
    r: Matrix3<f64>,
    t: Vector3<f64>,
}

/// Turns frame sets into beacon poses.
#[derive(Debug, Clone)]
pub struct PoseSolver {
    cams: Vec<(String, Cam)>,
    beacon: BeaconGeometry,
    gates: Gates,
}

/// Why a camera of the rig cannot be used.
fn not_ready(file: &std::path::Path, cam: &str, what: &str) -> CalibError {
    CalibError::Field {
        file: file.to_path_buf(),
        field: format!("cameras ({cam})"),
        detail: what.to_string(),
    }
}

/// A sphere seen in one camera: undistorted pixel candidates and their
/// standard errors.
struct Seen<'a> {
    cam: &'a str,
    view: &'a Cam,
    candidates: Vec<[f64; 2]>,
    sigmas: Vec<f64>,
}

/// The outcome for one sphere.
enum SphereResult {
    /// Triangulated from these views (one candidate of each camera).
    Ok(Triangulated, Vec<View>),
    Bad(String, Option<Triangulated>),
}

impl PoseSolver {
    /// A solver for `cameras` (the rig file's, in order) from `cal`, read
    /// from `file`: every camera must be in it with its extrinsics.
    pub fn new(
        cal: &Calibration,
        file: &std::path::Path,
        cameras: &[String],
        beacon: BeaconGeometry,
        gates: Gates,
    ) -> Result<PoseSolver, CalibError> {
        let mut cams = Vec::new();
        for name in cameras {
            let c = cal
                .camera(name)
                .ok_or_else(|| not_ready(file, name, "the camera is not in the file: run `paulctl calibrate intrinsics --camera NAME`"))?;
            let e = c.extrinsics.as_ref().ok_or_else(|| {
                not_ready(
                    file,
                    name,
                    "no extrinsics (rotation, translation_mm): run `paulctl calibrate extrinsics`",
                )
            })?;
            cams.push((
                name.clone(),
                Cam {
                    k: c.k(),
                    r: e.r(),
                    t: e.t(),
                    cal: c.clone(),
                },
            ));
        }
        Ok(PoseSolver {
            cams,
            beacon,
            gates,
        })
    }

    /// The cameras, in order.
    pub fn cameras(&self) -> impl Iterator<Item = &str> {
        self.cams.iter().map(|(n, _)| n.as_str())
    }

    /// The pose of one frame set, `seq` its number: the model fit on what
    /// every camera showed of each colour, started from the blob path
    /// ([`PoseSolver::solve_blobs`]); the blob path's alone when no camera
    /// said what it showed.
    pub fn solve(&self, set: &FrameSet, seq: u64) -> BeaconPose {
        let blob = self.solve_blobs(set, seq);
        match self.refit(set, &blob) {
            Refit::NoParts => blob,
            Refit::Pose(fit, reasons) => pose_of(
                set,
                seq,
                &reasons,
                placed(&self.beacon.model(), &fit.rotation, &fit.translation),
                &fit.rotation,
                fit.rms_px,
            ),
            Refit::NoFit(why) => {
                let mut pose = blob;
                pose.valid = false;
                pose.reason = Some(match pose.reason.take() {
                    Some(r) => format!("{r}; {why}"),
                    None => why,
                });
                pose
            }
        }
    }

    /// The pose of one frame set from the placed blobs alone (one centre
    /// per sphere per camera, triangulated): the model fit's fast start,
    /// and the baseline it is measured against.
    pub fn solve_blobs(&self, set: &FrameSet, seq: u64) -> BeaconPose {
        let mut reasons: Vec<String> = Vec::new();
        // Undistorted candidates per camera and sphere.
        let mut seen: [Vec<Seen>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        let mut missing: [Vec<&str>; 3] = [Vec::new(), Vec::new(), Vec::new()];
        for (name, cam) in &self.cams {
            let frame = set.frame(name);
            let Some(frame) = frame else {
                reasons.push(format!("{name}: no frame at this stamp"));
                continue;
            };
            for (s, key) in SPHERES.iter().enumerate() {
                let blobs: Vec<&Blob> = frame
                    .blobs
                    .iter()
                    .filter(|b| b.color == *key && b.u.is_finite() && b.v.is_finite())
                    .collect();
                let raw: Vec<[f64; 2]> = blobs.iter().map(|b| [b.u, b.v]).collect();
                if raw.is_empty() {
                    missing[s].push(name);
                    continue;
                }
                match undistort_pixels(&cam.cal, &raw) {
                    Ok(candidates) => seen[s].push(Seen {
                        cam: name,
                        view: cam,
                        candidates,
                        sigmas: blobs.iter().map(|b| centre_sigma_px(b.score)).collect(),
                    }),
                    Err(e) => {
                        reasons.push(format!("{name}: cannot undistort {key}: {}", e.message))
                    }
                }
            }
        }
        let mut centres: [Option<Triangulated>; 3] = [None, None, None];
        let mut observations: Vec<Observation> = Vec::new();
        let mut short = Vec::new();
        for (s, key) in SPHERES.iter().enumerate() {
            if seen[s].len() < 2 {
                short.push(s);
                let who = match seen[s].first() {
                    None => "seen by no camera".to_string(),
                    Some(one) => format!("seen by {} only", one.cam),
                };
                let lost = if missing[s].is_empty() {
                    String::new()
                } else {
                    format!(" (not detected by {})", missing[s].join(", "))
                };
                reasons.push(format!("{key}: {who}{lost}"));
                continue;
            }
            match self.sphere(key, &seen[s]) {
                SphereResult::Ok(t, views) => {
                    centres[s] = Some(t);
                    observations.extend(
                        views
                            .into_iter()
                            .map(|view| Observation { sphere: s, view }),
                    );
                }
                SphereResult::Bad(why, t) => {
                    reasons.push(why);
                    centres[s] = t;
                }
            }
        }
        // One sphere seen by one camera only, the rest fine: the rigid
        // beacon on the pixels, the missing views explained by occlusion.
        let mut lone_fit = None;
        if let ([s], [_]) = (short.as_slice(), reasons.as_slice()) {
            let known = centres.each_ref().map(|c| c.as_ref().map(|t| t.point));
            match self.recover_lone(*s, &seen, &missing, known, &observations, &reasons[0]) {
                Ok(fit) => lone_fit = Some(fit),
                Err(why) => reasons[0] = why,
            }
        }
        if let Some(fit) = lone_fit {
            let orientation = fit.rotation;
            return pose_of(
                set,
                seq,
                &[],
                placed(&self.beacon.model(), &fit.rotation, &fit.translation),
                &orientation,
                fit.rms_px,
            );
        }
        let point = |s: usize| centres[s].as_ref().map(|t| t.point);
        let mut spheres = Spheres {
            green: point(0).map_or([0.0; 3], Into::into),
            red: point(1).map_or([0.0; 3], Into::into),
            blue: point(2).map_or([0.0; 3], Into::into),
        };
        let all_res: Vec<f64> = centres
            .iter()
            .flatten()
            .flat_map(|t| t.residuals_px.iter().copied())
            .collect();
        let mut reprojection_px = if all_res.is_empty() {
            0.0
        } else {
            (all_res.iter().map(|r| r * r).sum::<f64>() / all_res.len() as f64).sqrt()
        };
        let mut orientation = UnitQuaternion::identity();
        if let (Some(g), Some(r), Some(b)) = (point(0), point(1), point(2)) {
            let model = self.beacon.model();
            match kabsch::fit(&model, &[g, r, b]) {
                Some(fit) if fit.rms_mm <= self.gates.geometry_mm => {
                    orientation = fit.rotation;
                    // The rigid beacon on the pixels, when that fits too.
                    let start = (fit.rotation, fit.translation);
                    if let Some(rigid) = rigid::refine(&model, &observations, start)
                        .filter(|p| p.rms_px <= self.gates.reprojection_px)
                    {
                        orientation = rigid.rotation;
                        spheres = placed(&model, &rigid.rotation, &rigid.translation);
                        reprojection_px = rigid.rms_px;
                    }
                }
                Some(fit) => {
                    orientation = fit.rotation;
                    reasons.push(format!(
                        "beacon: the three centres misfit its geometry by {:.1} mm RMS (over the {:.1} mm gate): a sphere is mis-detected",
                        fit.rms_mm, self.gates.geometry_mm
                    ));
                }
                None => reasons.push("beacon: the three centres are collinear".into()),
            }
        }
        pose_of(set, seq, &reasons, spheres, &orientation, reprojection_px)
    }

    /// Triangulates one sphere over the cameras that saw it.
    fn sphere(&self, key: &str, seen: &[Seen]) -> SphereResult {
        let combos: usize = seen.iter().map(|s| s.candidates.len()).product();
        if combos > MAX_COMBINATIONS {
            let many: Vec<String> = seen
                .iter()
                .filter(|s| s.candidates.len() > 1)
                .map(|s| format!("{} candidates in {}", s.candidates.len(), s.cam))
                .collect();
            return SphereResult::Bad(format!("{key}: ambiguous ({})", many.join(", ")), None);
        }
        let mut fits: Vec<(Triangulated, Vec<View>)> = Vec::new();
        for i in 0..combos {
            let mut rest = i;
            let views: Vec<View> = seen
                .iter()
                .map(|s| {
                    let c = rest % s.candidates.len();
                    rest /= s.candidates.len();
                    View {
                        k: s.view.k,
                        r: s.view.r,
                        t: s.view.t,
                        px: s.candidates[c],
                        sigma_px: s.sigmas[c],
                    }
                })
                .collect();
            if let Some(fit) = self.best_subset(views) {
                fits.push(fit);
            }
        }
        fits.sort_by(|a, b| a.0.rms_px.total_cmp(&b.0.rms_px));
        let Some((best, best_views)) = fits.first().cloned() else {
            let cams: Vec<&str> = seen.iter().map(|s| s.cam).collect();
            return SphereResult::Bad(
                format!(
                    "{key}: the rays of {} do not meet in front of the cameras",
                    cams.join(", ")
                ),
                None,
            );
        };
        let gate = self.gates.reprojection_px;
        if best.rms_px > gate {
            let per: Vec<String> = seen
                .iter()
                .zip(&best.residuals_px)
                .map(|(s, r)| format!("{} {r:.1} px", s.cam))
                .collect();
            return SphereResult::Bad(
                format!(
                    "{key}: reprojection error {:.1} px over the {gate:.1} px gate ({})",
                    best.rms_px,
                    per.join(", ")
                ),
                Some(best),
            );
        }
        let rival = fits[1..].iter().find(|(t, _)| {
            t.rms_px <= gate && (t.point - best.point).norm() > self.gates.ambiguity_mm
        });
        if rival.is_some() {
            let many: Vec<String> = seen
                .iter()
                .filter(|s| s.candidates.len() > 1)
                .map(|s| format!("{} candidates in {}", s.candidates.len(), s.cam))
                .collect();
            return SphereResult::Bad(
                format!("{key}: ambiguous ({} fit)", many.join(", ")),
                Some(best),
            );
        }
        SphereResult::Ok(best, best_views)
    }

    /// The triangulation of all views; with three or more views over the
    /// gate, the best one leaving one camera out, when that passes. With the
    /// views it used.
    fn best_subset(&self, views: Vec<View>) -> Option<(Triangulated, Vec<View>)> {
        let all = triangulate(&views)?;
        if all.rms_px <= self.gates.reprojection_px || views.len() < 3 {
            return Some((all, views));
        }
        let best = (0..views.len())
            .filter_map(|skip| {
                let sub: Vec<View> = views
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != skip)
                    .map(|(_, v)| *v)
                    .collect();
                triangulate(&sub).map(|t| (skip, t, sub))
            })
            .min_by(|a, b| a.1.rms_px.total_cmp(&b.1.rms_px));
        match best {
            Some((skip, t, sub)) if t.rms_px <= self.gates.reprojection_px => {
                tracing::debug!(
                    skipped = skip,
                    "one view left out of a sphere over the gate"
                );
                Some((t, sub))
            }
            _ => Some((all, views)),
        }
    }
}

/// The standard error of a blob's centre, pixels, from its score (the
/// camera's circularity scaled by the share of the outline that is the
/// sphere's own). A round blob with its outline free is placed to a few
/// hundredths of a pixel; one that another sphere's image or the arm
/// crowds is off by tenths, and more the less of it is free. Measured on
/// the simulated rig (`examples/accuracy.rs diag`, 1 115 found of 1 200
/// views, RMS error by score): 0.57 px below 0.3, 0.26 px from 0.3 to 0.5,
/// 0.20, 0.12 and 0.07 px in the next tenths, 0.05 px above 0.8; this line
/// near them weighs the beacon's fit on the pixels (bright LEDs, 200
/// poses: orientation 0.71° RMS counting every blob alike, 0.52° weighed).
fn centre_sigma_px(score: f64) -> f64 {
    let score = if score.is_finite() { score } else { 0.0 };
    (CENTRE_SIGMA_SLOPE_PX * (CLEAN_SCORE - score)).clamp(MIN_CENTRE_SIGMA_PX, MAX_CENTRE_SIGMA_PX)
}

/// The spheres of the beacon `model` placed by the rigid pose `rotation`,
/// `translation`.
fn placed(
    model: &[Vector3<f64>; 3],
    rotation: &UnitQuaternion<f64>,
    translation: &Vector3<f64>,
) -> Spheres {
    let place = |m: &Vector3<f64>| (rotation * m + translation).into();
    Spheres {
        green: place(&model[0]),
        red: place(&model[1]),
        blue: place(&model[2]),
    }
}

/// The published pose: valid when there is no reason against it.
fn pose_of(
    set: &FrameSet,
    seq: u64,
    reasons: &[String],
    spheres: Spheres,
    orientation: &UnitQuaternion<f64>,
    reprojection_px: f64,
) -> BeaconPose {
    BeaconPose {
        stamp_ns: set.stamp_ns,
        seq,
        valid: reasons.is_empty(),
        reason: (!reasons.is_empty()).then(|| reasons.join("; ")),
        position_mm: spheres.green,
        quaternion_wxyz: quat_wxyz(orientation),
        euler_zyx_deg: euler_zyx_deg(orientation),
        spheres_mm: spheres,
        reprojection_px,
    }
}

mod recover;
mod refit;
#[cfg(test)]
mod tests;

use refit::Refit;
