//! A cheap pass over a region's BGR pixels before any HSV conversion. The
//! region is cut into square tiles; a tile is kept when one of its pixels is
//! bright and saturated enough to pass some colour's band (a test on
//! `max(B, G, R)` and `max − min` that every pixel passing a band also
//! passes), and the kept tiles are grouped, 8-connected, into rectangles at
//! least a tile apart, each grown by one pixel. Every pixel that can pass a
//! band lies in a rectangle, every connected component of band pixels lies
//! whole in one of them with its neighbours, and every band pixel within a
//! tile of it lies in the same one: searching the rectangles finds exactly
//! what searching the region finds, at the cost of converting only the
//! pixels near something lit.

use opencv::core::Rect;

use super::HsvBand;

/// Side of a tile, pixels. At most this far from a component, another
/// colour's pixel is in the same rectangle.
pub const TILE: i32 = 16;

/// When the rectangles cover more than this share of the region, the region
/// is searched whole (a bright, colourful scene: grouping buys nothing).
const MAX_SHARE: f64 = 0.5;

/// Rows ahead of the scan whose bytes are asked of memory early: each row
/// of a region is a short run in a different page of the frame, where the
/// hardware's own prefetcher starts late.
const PREFETCH_ROWS: i32 = 4;

/// Asks for `bytes` to be brought into the cache (a hint: no effect on the
/// result, none at all off x86-64).
#[inline]
fn prefetch(bytes: &[u8]) {
    #[cfg(target_arch = "x86_64")]
    for line in bytes.chunks(64) {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        // SAFETY: SSE is part of x86-64, and a prefetch only hints: it
        // reads nothing and faults on no address.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(line.as_ptr().cast()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = bytes;
}

/// The test a pixel must pass to be worth an HSV conversion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gate {
    /// Lowest value (`max(B, G, R)`) of any band.
    v_min: u8,
    /// `255 · (max − min) ≥ s_floor · max`: saturation at least the lowest
    /// band's `sat_min − 1` (OpenCV rounds its 8-bit saturation, so a pixel
    /// of saturation `sat_min` may be a little under it before rounding).
    s_floor: u32,
}

impl Gate {
    /// The loosest of `bands`' thresholds.
    pub fn new(bands: &[HsvBand]) -> Gate {
        let (sat_min, val_min) = super::colour::loosest(bands);
        Gate {
            v_min: val_min,
            s_floor: u32::from(sat_min.saturating_sub(1)),
        }
    }

    /// Whether a B G R pixel may pass some band.
    #[inline]
    pub fn passes(&self, px: &[u8]) -> bool {
        let (b, g, r) = (u32::from(px[0]), u32::from(px[1]), u32::from(px[2]));
        let v = b.max(g).max(r);
        let m = b.min(g).min(r);
        v >= u32::from(self.v_min) && 255 * (v - m) >= self.s_floor * v
    }
}

/// The pass's buffers, reused from frame to frame.
#[derive(Debug, Default)]
pub struct Prefilter {
    flags: Vec<bool>,
    seen: Vec<bool>,
    stack: Vec<usize>,
    boxes: Vec<[i32; 4]>,
}

impl Prefilter {
    /// The rectangles of `region` (frame pixels) worth searching, in
    /// `rects`. `bgr` is the whole frame, `width` pixels a row, rows without
    /// padding. The region itself when it is mostly lit.
    pub fn rects(
        &mut self,
        bgr: &[u8],
        width: i32,
        region: Rect,
        gate: Gate,
        rects: &mut Vec<Rect>,
    ) {
        rects.clear();
        let (tw, th) = (
            (region.width + TILE - 1) / TILE,
            (region.height + TILE - 1) / TILE,
        );
        let (tw_u, th_u) = (tw as usize, th as usize);
        self.flags.clear();
        self.flags.resize(tw_u * th_u, false);
        let tile_bytes = TILE as usize * 3;
        let row_bytes = region.width as usize * 3;
        for y in 0..region.height {
            let start = ((region.y + y) as usize * width as usize + region.x as usize) * 3;
            if y + PREFETCH_ROWS < region.height {
                prefetch(&bgr[start + PREFETCH_ROWS as usize * width as usize * 3..][..row_bytes]);
            }
            let row = &bgr[start..start + row_bytes];
            let flags = &mut self.flags[(y / TILE) as usize * tw_u..][..tw_u];
            for (flag, chunk) in flags.iter_mut().zip(row.chunks(tile_bytes)) {
                if *flag {
                    continue;
                }
                // Most tiles of a dim scene fail on brightness alone: one
                // vectorised max over the tile's bytes.
                let brightest = chunk.iter().fold(0u8, |m, &b| m.max(b));
                if brightest < gate.v_min {
                    continue;
                }
                *flag = chunk.chunks_exact(3).any(|px| gate.passes(px));
            }
        }
        // 8-connected groups of kept tiles, as tile boxes [x0, y0, x1, y1).
        self.seen.clear();
        self.seen.resize(self.flags.len(), false);
        self.boxes.clear();
        for start in 0..self.flags.len() {
            if !self.flags[start] || self.seen[start] {
                continue;
            }
            self.seen[start] = true;
            self.stack.push(start);
            let (sx, sy) = ((start % tw_u) as i32, (start / tw_u) as i32);
            let mut b = [sx, sy, sx + 1, sy + 1];
            while let Some(i) = self.stack.pop() {
                let (x, y) = ((i % tw_u) as i32, (i / tw_u) as i32);
                b = [b[0].min(x), b[1].min(y), b[2].max(x + 1), b[3].max(y + 1)];
                for ny in (y - 1).max(0)..=(y + 1).min(th - 1) {
                    for nx in (x - 1).max(0)..=(x + 1).min(tw - 1) {
                        let j = ny as usize * tw_u + nx as usize;
                        if self.flags[j] && !self.seen[j] {
                            self.seen[j] = true;
                            self.stack.push(j);
                        }
                    }
                }
            }
            self.boxes.push(b);
        }
        // Boxes a tile apart: two groups whose boxes overlap or touch are
        // searched as one.
        let mut merged = true;
        while merged {
            merged = false;
            'outer: for i in 0..self.boxes.len() {
                for j in i + 1..self.boxes.len() {
                    let (a, c) = (self.boxes[i], self.boxes[j]);
                    if a[0] <= c[2] && c[0] <= a[2] && a[1] <= c[3] && c[1] <= a[3] {
                        self.boxes[i] = [
                            a[0].min(c[0]),
                            a[1].min(c[1]),
                            a[2].max(c[2]),
                            a[3].max(c[3]),
                        ];
                        self.boxes.swap_remove(j);
                        merged = true;
                        break 'outer;
                    }
                }
            }
        }
        // In pixels, one more on each side (a component's outline has its
        // outer neighbours), inside the region.
        let mut area = 0i64;
        for b in &self.boxes {
            let x0 = (region.x + b[0] * TILE - 1).max(region.x);
            let y0 = (region.y + b[1] * TILE - 1).max(region.y);
            let x1 = (region.x + b[2] * TILE + 1).min(region.x + region.width);
            let y1 = (region.y + b[3] * TILE + 1).min(region.y + region.height);
            area += i64::from(x1 - x0) * i64::from(y1 - y0);
            rects.push(Rect::new(x0, y0, x1 - x0, y1 - y0));
        }
        if area as f64 > MAX_SHARE * region.area() as f64 {
            rects.clear();
            rects.push(region);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::msg::Sphere;

    fn frame(w: i32, h: i32, lit: &[(i32, i32)]) -> Vec<u8> {
        let mut f = vec![40u8; (w * h * 3) as usize];
        for &(x, y) in lit {
            let i = ((y * w + x) * 3) as usize;
            f[i..i + 3].copy_from_slice(&[20, 240, 30]);
        }
        f
    }

    #[test]
    fn lit_pixels_are_covered_and_the_rest_skipped() {
        let gate = Gate::new(&Sphere::ALL.map(HsvBand::default_for));
        assert!(gate.passes(&[20, 240, 30]));
        assert!(!gate.passes(&[150, 160, 168]), "grey is skipped");
        assert!(!gate.passes(&[10, 60, 5]), "dark is skipped");
        let (w, h) = (200, 120);
        // Two pixels in neighbouring tiles (one group), one far away, one in
        // the frame's corner.
        let lit = [(20, 20), (37, 30), (150, 90), (199, 119)];
        let f = frame(w, h, &lit);
        let mut pre = Prefilter::default();
        let mut rects = Vec::new();
        let region = Rect::new(0, 0, w, h);
        pre.rects(&f, w, region, gate, &mut rects);
        assert_eq!(rects.len(), 3, "{rects:?}");
        for (x, y) in lit {
            let inside = rects
                .iter()
                .filter(|r| r.contains(opencv::core::Point::new(x, y)))
                .count();
            assert_eq!(inside, 1, "({x}, {y}) in {rects:?}");
        }
        let area: i32 = rects.iter().map(|r| r.area()).sum();
        assert!(area < w * h / 10, "{rects:?}");
        // Nothing lit: nothing to search; in a sub-region too.
        pre.rects(&frame(w, h, &[]), w, region, gate, &mut rects);
        assert!(rects.is_empty());
        pre.rects(&f, w, Rect::new(100, 60, 60, 40), gate, &mut rects);
        assert_eq!(rects, [Rect::new(147, 75, 13, 18)]);
    }
}
