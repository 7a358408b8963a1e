//! What a frame shows: the beacon's three spheres and the arm body, in the
//! rig frame (mm), with the LED command and the per-camera occlusions.

use paul_common::msg::{Occlusion, Spheres};

use super::draw::Bgr;
use super::RenderError;

/// Radius of a beacon sphere, mm (the default for [`Scene::sphere_radius_mm`]).
pub const SPHERE_RADIUS_MM: f64 = 10.0;
/// Radius of the arm body, mm (segments are 100 mm × 45 mm).
pub const BODY_RADIUS_MM: f64 = 22.5;

/// One of the beacon's spheres (the contract's [`Sphere`]).
pub use paul_common::msg::Sphere as SphereColor;

/// The spheres `occlusions` hide from camera `camera`, for [`Scene::occluded`].
pub fn occluded_for(camera: &str, occlusions: &[Occlusion]) -> Vec<SphereColor> {
    let mut out: Vec<SphereColor> = occlusions
        .iter()
        .filter(|o| o.camera == camera)
        .map(|o| o.sphere)
        .collect();
    out.sort();
    out.dedup();
    out
}

/// A sphere LED's emitted colour, unit-scale B G R (not perfectly pure,
/// like a real LED seen by a Bayer sensor).
pub fn sphere_bgr(sphere: SphereColor) -> Bgr {
    match sphere {
        SphereColor::Green => [0.15, 1.0, 0.05],
        SphereColor::Red => [0.05, 0.08, 1.0],
        SphereColor::Blue => [1.0, 0.2, 0.0],
    }
}

/// The state of the rig one frame shows, in the rig frame (mm).
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    /// The beacon's sphere centres.
    pub spheres: Spheres,
    /// LED brightness `[r, g, b]`, 0–255 (the beacon LED command).
    pub led_rgb: [u8; 3],
    /// Sphere radius, mm.
    pub sphere_radius_mm: f64,
    /// The arm's backbone, base to tip (may be empty).
    pub body: &'a [[f64; 3]],
    /// The arm body's radius, mm.
    pub body_radius_mm: f64,
    /// Spheres hidden from this camera (fault injection).
    pub occluded: &'a [SphereColor],
}

impl<'a> Scene<'a> {
    /// A scene with the default sphere and body radii and nothing occluded.
    pub fn new(spheres: Spheres, led_rgb: [u8; 3], body: &'a [[f64; 3]]) -> Scene<'a> {
        Scene {
            spheres,
            led_rgb,
            sphere_radius_mm: SPHERE_RADIUS_MM,
            body,
            body_radius_mm: BODY_RADIUS_MM,
            occluded: &[],
        }
    }

    /// Rejects non-finite points and non-positive radii.
    pub fn validate(&self) -> Result<(), RenderError> {
        let finite = |p: &[f64; 3]| p.iter().all(|v| v.is_finite());
        let s = &self.spheres;
        if ![s.green, s.red, s.blue].iter().all(finite) {
            return Err(RenderError::BadScene(
                "a sphere centre is not finite".into(),
            ));
        }
        if !self.body.iter().all(finite) {
            return Err(RenderError::BadScene(
                "a backbone point is not finite".into(),
            ));
        }
        for (name, r) in [
            ("sphere", self.sphere_radius_mm),
            ("body", self.body_radius_mm),
        ] {
            if !(r.is_finite() && r > 0.0) {
                return Err(RenderError::BadScene(format!(
                    "{name} radius must be positive"
                )));
            }
        }
        Ok(())
    }
}
