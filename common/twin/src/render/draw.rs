//! 2-D drawing primitives on a BGR8 buffer, each touching only the pixels of
//! its bounding box: anti-aliased shaded capsules (the arm body, the cube's
//! profiles), glowing spheres and filled convex polygons. Pixel `(x, y)`'s
//! centre is at coordinates `(x, y)` (OpenCV's convention), so a disc drawn
//! at `(u, v)` has its intensity centroid at `(u, v)`.

use super::noise::{add_sat, FrameNoise};

/// A colour, B G R, 0–255 scale.
pub type Bgr = [f32; 3];

/// A drawing target: a frame buffer and, optionally, the frame's noise
/// (added to every pixel an opaque primitive writes).
pub struct Canvas<'a> {
    pub data: &'a mut [u8],
    pub width: usize,
    pub height: usize,
    pub noise: Option<&'a FrameNoise<'a>>,
}

/// A straight cut across a tube's end: pixels beyond `point` in direction
/// `out` (a unit vector) are not drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cut {
    pub point: [f64; 2],
    pub out: [f64; 2],
}

impl Cut {
    /// Whether pixel `(x, y)` is cut away.
    #[inline]
    fn removes(&self, x: f64, y: f64) -> bool {
        (x - self.point[0]) * self.out[0] + (y - self.point[1]) * self.out[1] > 0.0
    }
}

/// Pixel ranges `[x0, x1) × [y0, y1)` covering a box around `(u, v)`.
type Bbox = (usize, usize, usize, usize);

/// The pixels `[xs, xe)` of row `y` within `[x0, x1)` that satisfy every
/// half-plane `n · p ≤ c` (conservatively: a pixel either side of a bound).
fn row_span(planes: &[([f64; 2], f64)], y: f64, x0: usize, x1: usize) -> Option<(usize, usize)> {
    let (mut lo, mut hi) = (x0 as f64, x1 as f64 - 1.0);
    for &(n, c) in planes {
        let rhs = c - n[1] * y;
        if n[0].abs() < 1e-9 {
            if rhs < -1e-9 {
                return None;
            }
        } else if n[0] > 0.0 {
            hi = hi.min((rhs / n[0]).floor() + 1.0);
        } else {
            lo = lo.max((rhs / n[0]).ceil() - 1.0);
        }
    }
    (lo <= hi).then(|| (lo as usize, hi as usize + 1))
}

impl Canvas<'_> {
    fn bbox(&self, umin: f64, umax: f64, vmin: f64, vmax: f64) -> Option<Bbox> {
        if !(umin.is_finite() && umax.is_finite() && vmin.is_finite() && vmax.is_finite()) {
            return None;
        }
        let x0 = umin.floor().max(0.0);
        let y0 = vmin.floor().max(0.0);
        let x1 = (umax.ceil() + 1.0).min(self.width as f64);
        let y1 = (vmax.ceil() + 1.0).min(self.height as f64);
        (x0 < x1 && y0 < y1).then_some((x0 as usize, x1 as usize, y0 as usize, y1 as usize))
    }

    /// Blends `colour` (plus this pixel's noise) over the pixel with `alpha`.
    #[inline]
    pub fn blend(&mut self, x: usize, y: usize, colour: Bgr, alpha: f32) {
        let i = (y * self.width + x) * 3;
        let noise = self.noise.map(|n| &n.row(y)[x * 3..x * 3 + 3]);
        for c in 0..3 {
            let n = noise.map_or(0, |n| n[c]);
            let target = add_sat(colour[c].clamp(0.0, 255.0) as u8, n) as f32;
            let old = self.data[i + c] as f32;
            self.data[i + c] = (old + alpha * (target - old) + 0.5) as u8;
        }
    }

    /// Adds light to a pixel (saturating).
    #[inline]
    fn add_light(&mut self, x: usize, y: usize, light: Bgr) {
        let i = (y * self.width + x) * 3;
        for (v, l) in self.data[i..i + 3].iter_mut().zip(light) {
            *v = (*v as f32 + l).min(255.0) as u8;
        }
    }

    /// A shaded capsule from `a` to `b` with radii `ra`, `rb` (pixels):
    /// brightest along its axis, darker toward its silhouette, like a lit
    /// cylinder. Its ends are round, except where a `cuts` entry cuts them.
    /// Each row is scanned only over the span the capsule can cover.
    pub fn capsule(
        &mut self,
        a: [f64; 2],
        b: [f64; 2],
        ra: f64,
        rb: f64,
        cuts: [Option<Cut>; 2],
        colour: Bgr,
    ) {
        let r = ra.max(rb) + 1.0;
        let Some((x0, x1, y0, y1)) = self.bbox(
            a[0].min(b[0]) - r,
            a[0].max(b[0]) + r,
            a[1].min(b[1]) - r,
            a[1].max(b[1]) + r,
        ) else {
            return;
        };
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = dx.hypot(dy);
        let len2 = (len * len).max(1e-12);
        // Half-planes `n · p ≤ c` bounding the capsule: the slab around its
        // axis, and its end cuts or, without one, the round cap's extent.
        let mut planes: Vec<([f64; 2], f64)> = Vec::with_capacity(4);
        if len > 1e-6 {
            let (ux, uy) = (dx / len, dy / len);
            let n = [-uy, ux];
            let na = n[0] * a[0] + n[1] * a[1];
            planes.push((n, na + r));
            planes.push(([uy, -ux], -na + r));
            let ua = ux * a[0] + uy * a[1];
            let ub = ux * b[0] + uy * b[1];
            if cuts[0].is_none() {
                planes.push(([-ux, -uy], -ua + r));
            }
            if cuts[1].is_none() {
                planes.push(([ux, uy], ub + r));
            }
        }
        for c in cuts.iter().flatten() {
            planes.push((c.out, c.out[0] * c.point[0] + c.out[1] * c.point[1]));
        }
        for y in y0..y1 {
            let Some((xs, xe)) = row_span(&planes, y as f64, x0, x1) else {
                continue;
            };
            let py = y as f64 - a[1];
            for x in xs..xe {
                if cuts.iter().flatten().any(|c| c.removes(x as f64, y as f64)) {
                    continue;
                }
                let px = x as f64 - a[0];
                let t = ((px * dx + py * dy) / len2).clamp(0.0, 1.0);
                let (ex, ey) = (px - t * dx, py - t * dy);
                let d = (ex * ex + ey * ey).sqrt();
                let rad = ra + t * (rb - ra);
                let alpha = (rad + 0.5 - d).clamp(0.0, 1.0) as f32;
                if alpha <= 0.0 {
                    continue;
                }
                // Shade by the distance to the axis line, not to the piece,
                // so consecutive pieces of a tube join without seams.
                let perp = if len > 1e-6 {
                    (px * dy - py * dx).abs() / len
                } else {
                    d
                };
                let s = (perp / rad).min(1.0);
                let shade = (0.5 + 0.5 * (1.0 - s * s).sqrt()) as f32;
                self.blend(x, y, colour.map(|c| c * shade), alpha);
            }
        }
    }

    /// A sphere of radius `r` px at `(u, v)`. `lit` (0–1) is the LED's
    /// brightness: its core takes the LED colour `hue` (unit-scale B G R) with
    /// a slightly whiter centre, and a glow of the same colour falls off
    /// outside it over `glow_extent × r`; unlit it is a dull, nearly grey
    /// plastic ball with no glow.
    #[allow(clippy::too_many_arguments)]
    pub fn sphere(
        &mut self,
        c: [f64; 2],
        r: f64,
        hue: Bgr,
        lit: f32,
        glow_gain: f32,
        glow_extent: f64,
    ) {
        let reach = if lit > 0.0 {
            r * (1.0 + glow_extent)
        } else {
            r
        } + 1.0;
        let Some((x0, x1, y0, y1)) =
            self.bbox(c[0] - reach, c[0] + reach, c[1] - reach, c[1] + reach)
        else {
            return;
        };
        let glow_len = (glow_extent * r / 3.0).max(0.5);
        let tail = (-((reach - r) / glow_len) as f32).exp().min(0.99);
        for y in y0..y1 {
            let py = y as f64 - c[1];
            for x in x0..x1 {
                let px = x as f64 - c[0];
                let d = (px * px + py * py).sqrt();
                if d > reach {
                    continue;
                }
                let alpha = (r + 0.5 - d).clamp(0.0, 1.0) as f32;
                if lit > 0.0 && alpha < 1.0 {
                    // exp(−x / len), shifted to reach exactly 0 at `reach`.
                    let fall = (-((d - r).max(0.0) / glow_len) as f32).exp();
                    let g = glow_gain * lit * ((fall - tail) / (1.0 - tail)).max(0.0);
                    self.add_light(x, y, hue.map(|h| 255.0 * h * g * (1.0 - alpha)));
                }
                if alpha > 0.0 {
                    let s = (d / r).min(1.0) as f32;
                    let shade = 0.45 + 0.55 * (1.0 - s * s).sqrt();
                    let unlit = hue.map(|h| (70.0 + 25.0 * h) * shade);
                    let white = 0.3 * (1.0 - s) * (1.0 - s);
                    let glow = hue.map(|h| 255.0 * (h * (1.0 - white) + white));
                    let colour = [0, 1, 2].map(|k| unlit[k] * (1.0 - lit) + glow[k] * lit);
                    self.blend(x, y, colour, alpha);
                }
            }
        }
    }

    /// A filled convex polygon (vertices in order, either winding), flat
    /// colour, hard edges. For static background shapes.
    pub fn convex_polygon(&mut self, pts: &[[f64; 2]], colour: Bgr) {
        if pts.len() < 3 {
            return;
        }
        let (mut umin, mut umax, mut vmin, mut vmax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in pts {
            umin = umin.min(p[0]);
            umax = umax.max(p[0]);
            vmin = vmin.min(p[1]);
            vmax = vmax.max(p[1]);
        }
        let Some((x0, x1, y0, y1)) = self.bbox(umin, umax, vmin, vmax) else {
            return;
        };
        let cross = |a: [f64; 2], b: [f64; 2], p: [f64; 2]| {
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        };
        for y in y0..y1 {
            for x in x0..x1 {
                let p = [x as f64, y as f64];
                let mut pos = true;
                let mut neg = true;
                for k in 0..pts.len() {
                    let s = cross(pts[k], pts[(k + 1) % pts.len()], p);
                    pos &= s >= 0.0;
                    neg &= s <= 0.0;
                }
                if pos || neg {
                    self.blend(x, y, colour, 1.0);
                }
            }
        }
    }
}
