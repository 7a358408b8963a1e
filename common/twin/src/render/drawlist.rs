//! A frame's scene as depth-sorted 2-D primitives for one camera (painter's
//! algorithm: each primitive is drawn far to near, by the distance from the
//! camera centre to its own centre): tubes as mitre-jointed capsules, and
//! the spheres.

use super::camera::{Camera, FIELD_MARGIN};
use super::draw::{Bgr, Canvas, Cut};
use super::scene::{sphere_bgr, Scene, SphereColor};

/// Longest piece of backbone drawn as one capsule, mm. Short pieces follow
/// the lens distortion and keep the depth order right.
const MAX_PIECE_MM: f64 = 15.0;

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
        let field = FIELD_MARGIN * cam.field_radius();
        let pts = resample(polyline, MAX_PIECE_MM);
        let proj: Vec<_> = pts
            .iter()
            .map(|&p| project_disc(cam, p, radius_mm, field))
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
        let field = FIELD_MARGIN * cam.field_radius();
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
            let Some((c, r)) = project_disc(cam, centre, r_eff, field) else {
                continue;
            };
            let lit = colour.brightness(scene.led_rgb) as f32 / 255.0;
            let prim = Prim::Sphere {
                c,
                r,
                hue: sphere_bgr(colour),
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
                if run < step * 0.25 && out.len() >= 2 {
                    out.pop();
                }
                out.push(prev);
            }
            let m = (len / step).ceil() as usize;
            out.extend((1..m).map(|j| lerp(prev, p, j as f64 / m as f64)));
            out.push(p);
            run = 0.0;
            continue;
        }
        run += len;
        if run >= step * 0.999 {
            out.push(p);
            run = 0.0;
        } else if k + 1 == rest.len() {
            // The end: fold a short last piece into the one before it.
            if run < step * 0.25 && out.len() >= 2 {
                out.pop();
            }
            out.push(p);
        }
    }
    out
}

/// The pixel of a point and the pixel radius of a disc of `radius_mm` around
/// it facing the camera (measured through the distortion, along the image's
/// horizontal), or `None` when it is behind the camera or outside `field`.
fn project_disc(cam: &Camera, p: [f64; 3], radius_mm: f64, field: f64) -> Option<([f64; 2], f64)> {
    let pc = cam.to_camera(p);
    let c = cam.project_camera_in_field(pc, field)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_keeps_the_ends_and_drops_repeated_points() {
        let line = [
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0],
            [0.0, 0.0, -5.0],
            [0.0, 0.0, -10.0],
            [0.0, 0.0, -10.0],
            [0.0, 0.0, -50.0],
            [0.0, 0.0, -50.0],
        ];
        let out = resample(&line, 15.0);
        assert_eq!(out.first(), Some(&[0.0, 0.0, 0.0]));
        assert_eq!(out.last(), Some(&[0.0, 0.0, -50.0]));
        for w in out.windows(2) {
            let len = dist(w[0], w[1]);
            assert!(
                len > 3.0 && len <= 15.0 + 1e-9,
                "piece of {len} mm in {out:?}"
            );
        }
    }
}
