//! What a frame shows: the beacon's three spheres and the arm body, in the
//! rig frame (mm), with the LED command and the per-camera occlusions.

use paul_common::msg::{Occlusion, Spheres};

use super::draw::Bgr;
use super::RenderError;

/// Radius of a beacon sphere, mm (the default for [`Scene::sphere_radius_mm`]).
pub const SPHERE_RADIUS_MM: f64 = 10.0;
/// Radius of the arm body, mm (segments are 100 mm × 45 mm).
pub const BODY_RADIUS_MM: f64 = 22.5;

/// One of the beacon's spheres.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SphereColor {
    Green,
    Red,
    Blue,
}

impl SphereColor {
    /// All three, in the order of [`SphereColor::key`]'s DESIGN §11 listing.
    pub const ALL: [SphereColor; 3] = [SphereColor::Green, SphereColor::Red, SphereColor::Blue];

    /// `green`, `red` or `blue`, as in the public JSON shapes.
    pub fn key(self) -> &'static str {
        match self {
            SphereColor::Green => "green",
            SphereColor::Red => "red",
            SphereColor::Blue => "blue",
        }
    }

    /// The colour of a key (`green`, `red`, `blue`).
    pub fn from_key(key: &str) -> Option<SphereColor> {
        SphereColor::ALL.into_iter().find(|c| c.key() == key)
    }

    /// The spheres `occlusions` hide from camera `camera` (unknown sphere
    /// keys are ignored), for [`Scene::occluded`].
    pub fn occluded_for(camera: &str, occlusions: &[Occlusion]) -> Vec<SphereColor> {
        let mut out: Vec<SphereColor> = occlusions
            .iter()
            .filter(|o| o.camera == camera)
            .filter_map(|o| SphereColor::from_key(&o.sphere))
            .collect();
        out.dedup();
        out
    }

    /// The sphere's centre in `spheres`.
    pub fn centre(self, spheres: &Spheres) -> [f64; 3] {
        match self {
            SphereColor::Green => spheres.green,
            SphereColor::Red => spheres.red,
            SphereColor::Blue => spheres.blue,
        }
    }

    /// Its LED's brightness in an `[r, g, b]` LED command.
    pub fn brightness(self, led_rgb: [u8; 3]) -> u8 {
        match self {
            SphereColor::Red => led_rgb[0],
            SphereColor::Green => led_rgb[1],
            SphereColor::Blue => led_rgb[2],
        }
    }

    /// The LED's emitted colour, unit-scale B G R (not perfectly pure, like
    /// a real LED seen by a Bayer sensor).
    pub fn bgr(self) -> Bgr {
        match self {
            SphereColor::Green => [0.15, 1.0, 0.05],
            SphereColor::Red => [0.05, 0.08, 1.0],
            SphereColor::Blue => [1.0, 0.2, 0.0],
        }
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
