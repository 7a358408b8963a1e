//! What a frame shows: the beacon's three spheres and the arm body, in the
//! rig frame, and how they become depth-sorted 2-D primitives for one camera
//! (painter's algorithm: each primitive is drawn far to near, by the distance
//! from the camera centre to its own centre).

use paul_common::msg::{Occlusion, Spheres};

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
    /// both ends. The polyline is resampled into pieces of about
    /// `MAX_PIECE_MM`; consecutive pieces meet at mitre cuts, so every pixel
    /// of the tube is drawn once.
    pub fn tube(&mut self, cam: &Camera, polyline: &[[f64; 3]], radius_mm: f64, colour: Bgr) {
        let eye = cam.centre();
        let pts = resample(polyline, MAX_PIECE_MM);
        let proj: Vec<_> = pts
            .iter()
            .map(|&p| project_disc(cam, p, radius_mm))
            .collect();
        let n = pts.len().saturating_sub(1);
        // Image direction of each piece, when it is long enough to have one.
        let dirs: Vec<Option<[f64; 2]>> = (0..n)
            .map(|i| match (proj[i], proj[i + 1]) {
                (Some((a, _)), Some((b, _))) => unit([b[0] - a[0], b[1] - a[1]], 0.5),
                _ => None,
            })
            .collect();
        for i in 0..n {
            let (Some((a, ra)), Some((b, rb)), Some(u)) = (proj[i], proj[i + 1], dirs[i]) else {
                if let (Some((a, ra)), Some((b, rb))) = (proj[i], proj[i + 1]) {
                    // Too short on screen for a direction: a round blob.
                    let depth = dist(eye, lerp(pts[i], pts[i + 1], 0.5));
                    let cuts = [None, None];
                    self.items.push((
                        depth,
                        Prim::Capsule {
                            a,
                            b,
                            ra,
                            rb,
                            cuts,
                            colour,
                        },
                    ));
                }
                continue;
            };
            let start = if i == 0 {
                Some(u)
            } else {
                dirs[i - 1].and_then(|p| unit([p[0] + u[0], p[1] + u[1]], 1e-3))
            };
            let end = if i + 1 == n {
                Some(u)
            } else {
                dirs[i + 1].and_then(|q| unit([q[0] + u[0], q[1] + u[1]], 1e-3))
            };
            let cuts = [
                start.map(|s| Cut {
                    point: a,
                    out: [-s[0], -s[1]],
                }),
                end.map(|e| Cut { point: b, out: e }),
            ];
            let depth = dist(eye, lerp(pts[i], pts[i + 1], 0.5));
            self.items.push((
                depth,
                Prim::Capsule {
                    a,
                    b,
                    ra,
                    rb,
                    cuts,
                    colour,
                },
            ));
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

/// `v` normalised, or `None` when it is shorter than `min`.
fn unit(v: [f64; 2], min: f64) -> Option<[f64; 2]> {
    let n = v[0].hypot(v[1]);
    (n >= min).then(|| [v[0] / n, v[1] / n])
}

/// The polyline's points, dropping those closer than `step` (along it) to
/// the last one kept, and splitting segments longer than `step`; both ends
/// are kept.
fn resample(polyline: &[[f64; 3]], step: f64) -> Vec<[f64; 3]> {
    let mut out: Vec<[f64; 3]> = Vec::with_capacity(polyline.len());
    let Some((&first, rest)) = polyline.split_first() else {
        return out;
    };
    out.push(first);
    let mut run = 0.0;
    for (k, &p) in rest.iter().enumerate() {
        let prev = polyline[k];
        let len = dist(prev, p);
        if len > step {
            if run > 0.0 {
                out.push(prev);
            }
            let m = (len / step).ceil() as usize;
            out.extend((1..m).map(|j| lerp(prev, p, j as f64 / m as f64)));
            out.push(p);
            run = 0.0;
            continue;
        }
        run += len;
        if run >= step * 0.999 || k + 1 == rest.len() {
            out.push(p);
            run = 0.0;
        }
    }
    out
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
