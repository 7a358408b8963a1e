//! One colour's search in one HSV view: the band's mask, its connected
//! components, the plausible ones counted, the most circular one kept and
//! its centroid refined with the pixels' brightness as weights, over its
//! core: the pixels bright and saturated enough to be the sphere's own disc
//! (its glow on a pale surface beside it is as bright, but paler). A sphere
//! partly hidden by another sphere's image or by the arm is centred instead
//! on a circle fitted to the free part of its outline (its centroid would
//! lean away from the hidden side), and one showing too little outline to
//! be placed is reported occluded. A whole sphere, one in front, keeps its
//! centroid; its score is scaled by the share of its outline that is free.

use opencv::core::{self, Mat, Rect, ToInputArray, CV_32S};
use opencv::imgproc;
use opencv::prelude::*;

use super::circle;
use super::prefilter::TILE;
use super::DetectorParams;

/// Least arc of free outline a fitted centre needs, radians (140°).
const MIN_COVERAGE: f64 = 2.45;
/// A ragged outline whose circle's centre is this far from the centroid,
/// pixels, belongs to a partly hidden sphere.
const OFF_CENTRE_PX: f64 = 1.0;
/// Least number of free outline points for a fit.
const MIN_POINTS: usize = 12;
/// Largest RMS misfit of the outline to its circle, pixels.
const MAX_FIT_RMS: f64 = 0.8;
/// A sphere is partly hidden when a quarter of its core's edges against
/// something lit lie this far inside the circle of its free outline, pixels
/// (a sphere in front has them on its rim, within a pixel).
const HIDDEN_DEPTH_PX: f64 = 1.5;
/// Largest standard error of a fitted centre, pixels: a sphere showing
/// too little outline to place it better is reported occluded.
const MAX_CENTRE_SIGMA: f64 = 0.3;

/// Buffers reused from search to search.
#[derive(Default)]
pub struct Scratch {
    labels: Mat,
    stats: Mat,
    centroids: Mat,
    outline: Vec<[f64; 2]>,
    near: Vec<u32>,
    blocked: Vec<[f64; 2]>,
    core: Vec<bool>,
}

/// The best candidate of a search, in full-frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    pub u: f64,
    pub v: f64,
    pub radius_px: f64,
    pub score: f64,
    /// The component's circularity (the score before any crowding share):
    /// what the best is chosen by.
    pub circularity: f64,
    pub area_px: i32,
    /// Partly hidden (by another sphere or the arm): centred on a circle
    /// fitted to its free outline.
    pub hidden: bool,
    /// Whether its centre is placed: `false` when it is partly hidden and
    /// too little of its outline shows (`u`, `v` are then the centroid of
    /// what shows).
    pub placed: bool,
    /// What shows of it: what the pose's model fit explains.
    pub seen: InView,
}

/// What shows of a sphere: the brightness-weighted centroid of its core
/// as it shows, and the core's area, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InView {
    pub u: f64,
    pub v: f64,
    pub area_px: f64,
}

/// What one search found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Search {
    pub best: Option<Found>,
    /// Components of plausible size.
    pub candidates: u32,
    /// The best one touches the region's border inside the frame, so it may
    /// be cut: a tracking search then falls back to the full frame.
    pub cut: bool,
}

impl Search {
    pub const NONE: Search = Search {
        best: None,
        candidates: 0,
        cut: false,
    };

    /// Adds another part of the same region's search: candidates add up,
    /// a placed best beats one not placed, then the more circular wins (the
    /// earlier one on a tie).
    pub fn merge(&mut self, other: Search) {
        self.candidates += other.candidates;
        if let Some(b) = other.best {
            let rank = |f: &Found| (f.placed, f.circularity);
            if self.best.is_none_or(|a| {
                rank(&b).partial_cmp(&rank(&a)) == Some(std::cmp::Ordering::Greater)
            }) {
                self.best = Some(b);
                self.cut = other.cut;
            }
        }
    }
}

/// Circularity from the component's area and bounding box: 1 for a filled
/// disc, lower for an elongated, hollow or ragged shape.
pub fn circularity(area: i32, w: i32, h: i32) -> f64 {
    if w <= 0 || h <= 0 {
        return 0.0;
    }
    let (w, h) = (f64::from(w), f64::from(h));
    let aspect = w.min(h) / w.max(h);
    let fill = f64::from(area) / (std::f64::consts::FRAC_PI_4 * w * h);
    aspect * fill.min(1.0 / fill)
}

/// Searches `value`, the brightness (HSV value) of rectangle `at` of a
/// frame spanning `full`, for colour `colour` (an index of `p.bands`);
/// `masks` are the three bands' masks of the same pixels. `region` is the
/// search's whole region (`at` is all of it or a part of it holding every
/// pixel lit there): a component touching its border inside the frame may
/// be cut.
#[allow(clippy::too_many_arguments)]
pub fn search<M: MatTraitConst + ToInputArray>(
    value: &impl MatTraitConst,
    saturation: &impl MatTraitConst,
    masks: [&M; 3],
    at: Rect,
    region: Rect,
    full: Rect,
    colour: usize,
    p: &DetectorParams,
    s: &mut Scratch,
) -> opencv::Result<Search> {
    let band = p.bands[colour];
    if core::count_non_zero(masks[colour])? == 0 {
        return Ok(Search::NONE);
    }
    let n = imgproc::connected_components_with_stats(
        masks[colour],
        &mut s.labels,
        &mut s.stats,
        &mut s.centroids,
        8,
        CV_32S,
    )?;
    let mut candidates = 0u32;
    let mut best: Option<(i32, f64, [i32; 4])> = None;
    // (label, area, circularity, bbox)
    let mut sliver: Option<(i32, i32, f64, [i32; 4])> = None;
    for label in 1..n {
        let stat = |k: i32| s.stats.at_2d::<i32>(label, k).copied();
        let area = stat(imgproc::CC_STAT_AREA)?;
        if area < p.min_area_px || area > p.max_area_px {
            continue;
        }
        candidates += 1;
        let bbox = [
            stat(imgproc::CC_STAT_LEFT)?,
            stat(imgproc::CC_STAT_TOP)?,
            stat(imgproc::CC_STAT_WIDTH)?,
            stat(imgproc::CC_STAT_HEIGHT)?,
        ];
        let score = circularity(area, bbox[2], bbox[3]);
        if score < p.min_score {
            // Too ragged to place (a sliver beside a nearer sphere): only
            // what shows of it, when nothing rounder is found.
            if p.outline_fit && sliver.is_none_or(|(_, a, _, _)| area > a) {
                sliver = Some((label, area, score, bbox));
            }
            continue;
        }
        if best.is_none_or(|(_, b, _)| score > b) {
            best = Some((label, score, bbox));
        }
    }
    let only_shows = best.is_none() && sliver.is_some();
    let best = best.or(sliver.map(|(label, _, circ, b)| (label, circ, b)));
    let Some((label, circ, [x, y, w, h])) = best else {
        return Ok(Search {
            best: None,
            candidates,
            cut: false,
        });
    };
    // Each pixel weighs by its brightness above a floor set between the
    // band's threshold and the component's peak: the glowing core counts
    // fully, the threshold's jagged edge and the halo around the rim (where
    // a neighbour's glow also tints it) little or not at all.
    let (mut peak, mut sat_peak) = (0u8, 0u8);
    for row in y..y + h {
        let labels = s.labels.at_row::<i32>(row)?;
        let pixels = value.at_row::<u8>(row)?;
        let sats = saturation.at_row::<u8>(row)?;
        for col in x as usize..(x + w) as usize {
            if labels[col] == label {
                peak = peak.max(pixels[col]);
                sat_peak = sat_peak.max(sats[col]);
            }
        }
    }
    // The sphere's own light is vivid; its glow on a pale surface beside it
    // (the arm, a wall) is as bright but paler, and would pull the centre.
    let pale = Pale {
        sat_floor: f64::from(band.sat_min)
            + p.sat_floor * f64::from(sat_peak.saturating_sub(band.sat_min)),
        centre: [
            *s.centroids.at_2d::<f64>(label, 0)?,
            *s.centroids.at_2d::<f64>(label, 1)?,
        ],
        inner_sq: {
            let area = f64::from(*s.stats.at_2d::<i32>(label, imgproc::CC_STAT_AREA)?);
            area / std::f64::consts::PI * PALE_INNER_SHARE.powi(2)
        },
    };
    let floor =
        f64::from(band.val_min) + p.weight_floor * f64::from(peak.saturating_sub(band.val_min));
    // The core (the pixels that weigh), box row by box row: the outline
    // below is traced around it.
    let (bw, bh) = (w as usize, h as usize);
    s.core.clear();
    s.core.resize(bw * bh, false);
    let (mut sw, mut sx, mut sy, mut area, mut core_area) = (0.0, 0.0, 0.0, 0i32, 0i32);
    for row in y..y + h {
        let labels = s.labels.at_row::<i32>(row)?;
        let pixels = value.at_row::<u8>(row)?;
        let sats = saturation.at_row::<u8>(row)?;
        let core_row = &mut s.core[(row - y) as usize * bw..][..bw];
        for col in x..x + w {
            let c = col as usize;
            if labels[c] == label {
                area += 1;
                let wgt = f64::from(pixels[c]) - floor;
                if wgt > 0.0 && !pale.is(col, row, sats[c]) {
                    core_row[(col - x) as usize] = true;
                    core_area += 1;
                    sw += wgt;
                    sx += wgt * f64::from(col);
                    sy += wgt * f64::from(row);
                }
            }
        }
    }
    if sw <= 0.0 {
        // A flat component: every pixel at the peak.
        sw = 1.0;
        sx = f64::from(x) + f64::from(w - 1) / 2.0;
        sy = f64::from(y) + f64::from(h - 1) / 2.0;
    }
    let (mut u, mut v) = (sx / sw, sy / sw);
    let seen = InView {
        u: f64::from(at.x) + u,
        v: f64::from(at.y) + v,
        area_px: f64::from(core_area.max(1)),
    };
    let mut placed = !only_shows;
    let mut score = circ;
    let bbox = [x, y, w, h];
    let mut hidden = false;
    if p.outline_fit && placed {
        let core = Core {
            labels: &s.labels,
            mask: &s.core,
            label,
            floor,
            val_min: band.val_min,
        };
        let (free, total) = core.outline(value, bbox, &mut s.outline, &mut s.blocked)?;
        if !s.blocked.is_empty() {
            // Something lit touches the core (another sphere, the arm): the
            // score tells how much of the outline is the sphere's own.
            score *= free as f64 / total as f64;
            let foreign = Foreign::new(masks, bbox, colour, &mut s.near)?;
            let beside = foreign.any();
            // Where the core meets something lit, that edge lies on the
            // sphere's own circle (or outside it: its glow on a bright
            // background) when the sphere is in front, and well inside it
            // when it is partly behind.
            let mut fitted = None;
            let whole = circle::fit(&s.outline);
            match whole {
                Some(c) if c.rms <= MAX_FIT_RMS => {
                    let mut depth: Vec<f64> = s
                        .blocked
                        .iter()
                        .map(|q| (q[0] - c.u).hypot(q[1] - c.v) - c.r)
                        .collect();
                    depth.sort_by(f64::total_cmp);
                    hidden = depth[depth.len() / 4] < -HIDDEN_DEPTH_PX;
                }
                // A ragged outline: hidden when its circle is off the
                // centroid, or (none) when little of it is free beside
                // another sphere.
                Some(c) => hidden = (c.u - u).hypot(c.v - v) > OFF_CENTRE_PX,
                None => hidden = beside && 2 * free < total,
            }
            if hidden {
                // The other sphere's glow brightens the outline near it.
                let keep_off = (foreign.margin * 2 / 3).max(1);
                let all = s.outline.clone();
                s.outline.retain(|q| {
                    foreign.near(q[0].round() as i32, q[1].round() as i32, keep_off) == 0
                });
                fitted = fit_outline(&mut s.outline)
                    .or_else(|| {
                        let mut all = all;
                        fit_outline(&mut all)
                    })
                    .filter(|c| c.centre_sigma <= MAX_CENTRE_SIGMA);
            }
            match (hidden, fitted) {
                (false, _) => {}
                (true, Some(c)) => {
                    u = c.u;
                    v = c.v;
                }
                // Too little of it shows to place it: occluded, only what
                // shows is reported.
                (true, None) => placed = false,
            }
        }
    }
    let (fx, fy) = (at.x + x, at.y + y);
    let cut = (fx == region.x && region.x > full.x)
        || (fy == region.y && region.y > full.y)
        || (fx + w == region.x + region.width && region.x + region.width < full.x + full.width)
        || (fy + h == region.y + region.height && region.y + region.height < full.y + full.height);
    Ok(Search {
        best: Some(Found {
            u: f64::from(at.x) + u,
            v: f64::from(at.y) + v,
            radius_px: (f64::from(area) / std::f64::consts::PI).sqrt(),
            score,
            circularity: circ,
            area_px: area,
            hidden,
            placed,
            seen,
        }),
        candidates,
        cut,
    })
}

/// Other colours' band pixels around a component: a summed-area table of
/// them over its box grown by a margin (a quarter of its size, at least
/// 3 px, at most a prefilter tile, so that every such pixel within the
/// margin of the component is in the same view).
struct Foreign<'a> {
    x0: i32,
    y0: i32,
    w: usize,
    h: usize,
    margin: i32,
    /// `sat[r * (w + 1) + c]`: foreign pixels in rows `..r`, columns `..c`.
    sat: &'a [u32],
}

impl<'a> Foreign<'a> {
    fn new<M: MatTraitConst + ToInputArray>(
        masks: [&M; 3],
        [x, y, w, h]: [i32; 4],
        colour: usize,
        sat: &'a mut Vec<u32>,
    ) -> opencv::Result<Foreign<'a>> {
        let size = masks[colour].size()?;
        let margin = (w.max(h) / 4).clamp(3, TILE);
        let (x0, x1) = ((x - margin).max(0), (x + w + margin).min(size.width));
        let (y0, y1) = ((y - margin).max(0), (y + h + margin).min(size.height));
        let (ww, wh) = ((x1 - x0) as usize, (y1 - y0) as usize);
        let (a, b) = match colour {
            0 => (masks[1], masks[2]),
            1 => (masks[0], masks[2]),
            _ => (masks[0], masks[1]),
        };
        sat.clear();
        sat.resize((wh + 1) * (ww + 1), 0);
        if core::count_non_zero(a)? + core::count_non_zero(b)? > 0 {
            for r in 0..wh {
                let row = y0 + r as i32;
                let span = x0 as usize..x1 as usize;
                let (ra, rb) = (
                    &a.at_row::<u8>(row)?[span.clone()],
                    &b.at_row::<u8>(row)?[span],
                );
                let mut run = 0;
                for (c, (pa, pb)) in ra.iter().zip(rb).enumerate() {
                    run += u32::from((pa | pb) != 0);
                    sat[(r + 1) * (ww + 1) + c + 1] = sat[r * (ww + 1) + c + 1] + run;
                }
            }
        }
        Ok(Foreign {
            x0,
            y0,
            w: ww,
            h: wh,
            margin,
            sat,
        })
    }

    /// Whether there is any.
    fn any(&self) -> bool {
        self.sat[self.sat.len() - 1] > 0
    }

    /// Foreign pixels within `d` (Chebyshev) of view pixel `(x, y)`.
    fn near(&self, x: i32, y: i32, d: i32) -> u32 {
        let clamp = |v: i32, n: usize| v.clamp(0, n as i32) as usize;
        let (c0, c1) = (
            clamp(x - d - self.x0, self.w),
            clamp(x + d + 1 - self.x0, self.w),
        );
        let (r0, r1) = (
            clamp(y - d - self.y0, self.h),
            clamp(y + d + 1 - self.y0, self.h),
        );
        let at = |r: usize, c: usize| self.sat[r * (self.w + 1) + c];
        at(r1, c1) + at(r0, c0) - at(r0, c1) - at(r1, c0)
    }
}

/// The glowing core of one component: its pixels brighter than `floor`
/// and not [`Pale`] (the sphere's own disc, not its glow on a pale
/// surface), marked in `mask` over the component's box, row by row.
struct Core<'a> {
    labels: &'a Mat,
    mask: &'a [bool],
    label: i32,
    floor: f64,
    val_min: u8,
}

/// Share of a component's equivalent radius, around its centroid, inside
/// which a pale pixel still counts: a lit sphere's disc is whiter at its
/// centre, its glow on a pale surface lies outside its rim.
const PALE_INNER_SHARE: f64 = 0.5;

/// Which of a component's pixels are too pale to be the sphere's disc:
/// less saturated than `sat_floor`, outside the inner disc around the
/// component's centroid.
#[derive(Debug, Clone, Copy)]
struct Pale {
    sat_floor: f64,
    centre: [f64; 2],
    inner_sq: f64,
}

impl Pale {
    fn is(&self, col: i32, row: i32, sat: u8) -> bool {
        f64::from(sat) < self.sat_floor
            && (f64::from(col) - self.centre[0]).powi(2) + (f64::from(row) - self.centre[1]).powi(2)
                > self.inner_sq
    }
}

impl Core<'_> {
    /// The core's outline where it fades into its own halo or into the
    /// dark (sub-pixel: where the brightness crosses the floor between a
    /// core pixel and its row or column neighbour), into `out`. An edge
    /// against anything else lit (another sphere, another colour's glow,
    /// the arm, its own glow on a pale surface) is not the sphere's own
    /// outline and is left out. Returns
    /// the free edges and all the core's edges.
    fn outline(
        &self,
        value: &impl MatTraitConst,
        [x, y, w, h]: [i32; 4],
        out: &mut Vec<[f64; 2]>,
        blocked: &mut Vec<[f64; 2]>,
    ) -> opencv::Result<(usize, usize)> {
        out.clear();
        blocked.clear();
        let size = value.size()?;
        let (mut free, mut total) = (0, 0);
        // One edge between core pixel `a` and neighbour `b` (brightness,
        // label), `b` offset by `step` from `a` at `pos`.
        let mut edge = |pos: [f64; 2], step: [f64; 2], a: u8, b: (u8, i32)| {
            total += 1;
            let (va, vb) = (f64::from(a), f64::from(b.0));
            if vb >= self.floor || (b.1 != self.label && b.0 >= self.val_min) {
                blocked.push([pos[0] + 0.5 * step[0], pos[1] + 0.5 * step[1]]);
                return;
            }
            free += 1;
            let t = (va - self.floor) / (va - vb);
            out.push([pos[0] + t * step[0], pos[1] + t * step[1]]);
        };
        // Outside the box nothing is core.
        let is_core = |col: i32, row: i32| {
            (x..x + w).contains(&col)
                && (y..y + h).contains(&row)
                && self.mask[(row - y) as usize * w as usize + (col - x) as usize]
        };
        for row in y..y + h {
            let labels = self.labels.at_row::<i32>(row)?;
            let pixels = value.at_row::<u8>(row)?;
            for col in (x - 1).max(0)..(x + w).min(size.width - 1) {
                let (i, j) = (col as usize, col as usize + 1);
                let (ci, cj) = (is_core(col, row), is_core(col + 1, row));
                let r = f64::from(row);
                if ci && !cj {
                    edge(
                        [f64::from(col), r],
                        [1.0, 0.0],
                        pixels[i],
                        (pixels[j], labels[j]),
                    );
                } else if cj && !ci {
                    edge(
                        [f64::from(col) + 1.0, r],
                        [-1.0, 0.0],
                        pixels[j],
                        (pixels[i], labels[i]),
                    );
                }
            }
        }
        for row in (y - 1).max(0)..(y + h).min(size.height - 1) {
            let (la, lb) = (
                self.labels.at_row::<i32>(row)?,
                self.labels.at_row::<i32>(row + 1)?,
            );
            let (pa, pb) = (value.at_row::<u8>(row)?, value.at_row::<u8>(row + 1)?);
            for c in x as usize..(x + w) as usize {
                let (ca, cb) = (is_core(c as i32, row), is_core(c as i32, row + 1));
                let col = c as f64;
                if ca && !cb {
                    edge([col, f64::from(row)], [0.0, 1.0], pa[c], (pb[c], lb[c]));
                } else if cb && !ca {
                    edge(
                        [col, f64::from(row) + 1.0],
                        [0.0, -1.0],
                        pb[c],
                        (pa[c], la[c]),
                    );
                }
            }
        }
        Ok((free, total))
    }
}

/// The circle of an outline, once refitted without its outliers, when it
/// is well determined.
fn fit_outline(pts: &mut Vec<[f64; 2]>) -> Option<circle::Circle> {
    let first = circle::fit(pts)?;
    let tol = (2.5 * first.rms).max(0.5);
    pts.retain(|p| ((p[0] - first.u).hypot(p[1] - first.v) - first.r).abs() <= tol);
    let c = circle::fit(pts)?;
    (pts.len() >= MIN_POINTS && c.coverage >= MIN_COVERAGE && c.rms <= MAX_FIT_RMS).then_some(c)
}

#[cfg(test)]
mod tests {
    use super::circularity;

    #[test]
    fn a_disc_is_circular_and_a_streak_is_not() {
        // A disc of radius 10: about 317 pixels in a 21x21 box.
        assert!(circularity(317, 21, 21) > 0.85);
        assert!(circularity(60, 30, 3) < 0.15);
        // A hollow ring fills little of its box.
        assert!(circularity(120, 20, 20) < 0.45);
        assert_eq!(circularity(10, 0, 3), 0.0);
    }
}
