//! What a frame shows: the beacon's three spheres and the arm body, in the
//! rig frame, and how they become depth-sorted 2-D primitives for one camera
//! (painter's algorithm: each primitive is drawn far to near, by the distance
//! from the camera centre to its own centre).

use paul_common::msg::Spheres;

use super::camera::Camera;
use super::draw::{Bgr, Canvas, Cut};
use super::RenderError;

/// Radius of a beacon sphere, mm (the default for [`Scene::sphere_radius_mm`]).
pub const SPHERE_RADIUS_MM: f64 = 10.0;
/// Radius of the arm body, mm (segments are 100 mm × 45 mm).
pub const BODY_RADIUS_MM: f64 = 22.5;
/// Longest piece of backbone drawn as one capsule, mm. Short pieces follow
/// the lens distortion and keep the depth order right.
const MAX_PIECE_MM: f64 = 15.0;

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

/// How a sphere looks, from the renderer's parameters.
#[derive(Debug, Clone, Copy)]
pub struct SphereLook {
    pub glow_gain: f32,
    pub glow_extent: f64,
}

/// A primitive ready to draw.
#[derive(Debug, Clone, Copy)]
enum Prim {
    Capsule {
        a: [f64; 2],
        b: [f64; 2],
        ra: f64,
        rb: f64,
        /// The tube's end cuts that apply to this piece.
        cuts: [Option<Cut>; 2],
        colour: Bgr,
    },
    Sphere {
        c: [f64; 2],
        r: f64,
        hue: Bgr,
        lit: f32,
    },
}

/// Primitives of one frame with their depths, reused between frames.
#[derive(Debug, Default)]
pub struct DrawList {
    items: Vec<(f64, Prim)>,
}

impl DrawList {
    /// Adds a tube of radius `radius_mm` along `polyline`, cut flat at
    /// both ends.
    pub fn tube(&mut self, cam: &Camera, polyline: &[[f64; 3]], radius_mm: f64, colour: Bgr) {
        let eye = cam.centre();
        let total: f64 = polyline.windows(2).map(|w| dist(w[0], w[1])).sum();
        let first = self.items.len();
        let mut along = 0.0;
        // Pieces within a radius (twice, for safety) of an end get its cut.
        let mut near_end = Vec::new();
        for w in polyline.windows(2) {
            let (p, q) = (w[0], w[1]);
            let len = dist(p, q);
            let n = ((len / MAX_PIECE_MM).ceil() as usize).max(1);
            let at = |k: usize| lerp(p, q, k as f64 / n as f64);
            for k in 0..n {
                let (a, b) = (at(k), at(k + 1));
                let s0 = along + len * k as f64 / n as f64;
                let s1 = along + len * (k + 1) as f64 / n as f64;
                let (Some((pa, ra)), Some((pb, rb))) = (
                    project_disc(cam, a, radius_mm),
                    project_disc(cam, b, radius_mm),
                ) else {
                    continue;
                };
                let depth = dist(eye, lerp(a, b, 0.5));
                let prim = Prim::Capsule {
                    a: pa,
                    b: pb,
                    ra,
                    rb,
                    cuts: [None, None],
                    colour,
                };
                near_end.push([s0 < 2.0 * radius_mm, s1 > total - 2.0 * radius_mm]);
                self.items.push((depth, prim));
            }
            along += len;
        }
        let pieces = &mut self.items[first..];
        let ends = match (pieces.first(), pieces.last()) {
            (
                Some((_, Prim::Capsule { a: a0, b: b0, .. })),
                Some((_, Prim::Capsule { a: a1, b: b1, .. })),
            ) => [cut(*a0, *b0, 1.0), cut(*b1, *a1, 1.0)],
            _ => return,
        };
        for ((_, prim), near) in pieces.iter_mut().zip(near_end) {
            if let Prim::Capsule { cuts, .. } = prim {
                for e in 0..2 {
                    if near[e] {
                        cuts[e] = ends[e];
                    }
                }
            }
        }
    }

    /// Adds the scene's spheres (except the occluded ones) and its body.
    pub fn scene(&mut self, cam: &Camera, scene: &Scene, body_colour: Bgr) {
        self.tube(cam, scene.body, scene.body_radius_mm, body_colour);
        let eye = cam.centre();
        for colour in SphereColor::ALL {
            if scene.occluded.contains(&colour) {
                continue;
            }
            let centre = colour.centre(&scene.spheres);
            let d = dist(eye, centre);
            if d <= scene.sphere_radius_mm {
                continue;
            }
            // The silhouette's half-angle is asin(R / d); its tangent gives
            // the radius on the focal plane.
            let r_eff =
                scene.sphere_radius_mm * d / (d * d - scene.sphere_radius_mm.powi(2)).sqrt();
            let Some((c, r)) = project_disc(cam, centre, r_eff) else {
                continue;
            };
            let lit = colour.brightness(scene.led_rgb) as f32 / 255.0;
            let prim = Prim::Sphere {
                c,
                r,
                hue: colour.bgr(),
                lit,
            };
            self.items.push((d, prim));
        }
    }

    /// Draws everything, far to near.
    pub fn draw(&mut self, canvas: &mut Canvas, look: SphereLook) {
        self.items.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, prim) in &self.items {
            match *prim {
                Prim::Capsule {
                    a,
                    b,
                    ra,
                    rb,
                    cuts,
                    colour,
                } => canvas.capsule(a, b, ra, rb, cuts, colour),
                Prim::Sphere { c, r, hue, lit } => {
                    canvas.sphere(c, r, hue, lit, look.glow_gain, look.glow_extent)
                }
            }
        }
    }
}

/// The half-plane beyond `end` away from `inner`, when they are apart.
fn cut(end: [f64; 2], inner: [f64; 2], min_px: f64) -> Option<Cut> {
    let d = [end[0] - inner[0], end[1] - inner[1]];
    let n = (d[0] * d[0] + d[1] * d[1]).sqrt();
    (n >= min_px).then(|| Cut {
        point: end,
        out: [d[0] / n, d[1] / n],
    })
}

/// The pixel of a point and the pixel radius of a disc of `radius_mm` around
/// it facing the camera (measured through the distortion, along the image's
/// horizontal), or `None` when it is behind the camera.
fn project_disc(cam: &Camera, p: [f64; 3], radius_mm: f64) -> Option<([f64; 2], f64)> {
    let pc = cam.to_camera(p);
    let c = cam.project_camera(pc)?;
    let e = cam.project_camera([pc[0] + radius_mm, pc[1], pc[2]])?;
    let r = ((e[0] - c[0]).powi(2) + (e[1] - c[1]).powi(2)).sqrt();
    Some((c, r))
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn lerp(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i] + t * (b[i] - a[i]))
}
