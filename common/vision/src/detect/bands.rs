//! One pass from a region's BGR pixels to what the search reads: each
//! colour's band mask and the brightness plane. It computes OpenCV's 8-bit
//! HSV (`cvtColor(COLOR_BGR2HSV)`: the same fixed-point tables and
//! rounding, so the same hue, saturation and value for every pixel) and
//! tests the bands as `inRange` does, without writing the HSV image or
//! going over the pixels once per range. The search only reads the value
//! channel (`max(B, G, R)`), so that is the one plane kept.

use std::sync::OnceLock;

use opencv::core::{Mat, Rect, Scalar, CV_8UC1};
use opencv::prelude::*;

use super::HsvBand;

/// OpenCV's fixed-point shift of its 8-bit HSV conversion.
const HSV_SHIFT: u32 = 12;

/// OpenCV's division tables of the 8-bit HSV conversion (hue range 180).
struct Tables {
    /// `255 << 12 / v`, rounded: saturation from `max − min`.
    sdiv: [i32; 256],
    /// `180 << 12 / (6 · diff)`, rounded: hue from the channel differences.
    hdiv: [i32; 256],
}

fn tables() -> &'static Tables {
    static TABLES: OnceLock<Tables> = OnceLock::new();
    TABLES.get_or_init(|| {
        let mut t = Tables {
            sdiv: [0; 256],
            hdiv: [0; 256],
        };
        for i in 1..256 {
            let d = f64::from(i);
            // `saturate_cast<int>` of a double: rounded half to even.
            t.sdiv[i as usize] = (f64::from(255 << HSV_SHIFT) / d).round_ties_even() as i32;
            t.hdiv[i as usize] = (f64::from(180 << HSV_SHIFT) / (6.0 * d)).round_ties_even() as i32;
        }
        t
    })
}

/// Hue (0–179) and saturation of a B G R pixel whose largest channel is
/// `v` and smallest `vmin`, exactly as OpenCV's `RGB2HSV_b` computes them.
#[inline]
fn hue_sat(t: &Tables, [b, g, r]: [i32; 3], v: i32, vmin: i32) -> (i32, i32) {
    let half = 1 << (HSV_SHIFT - 1);
    let diff = v - vmin;
    let s = (diff * t.sdiv[v as usize] + half) >> HSV_SHIFT;
    let h = if v == r {
        g - b
    } else if v == g {
        b - r + 2 * diff
    } else {
        r - g + 4 * diff
    };
    let h = (h * t.hdiv[diff as usize] + half) >> HSV_SHIFT;
    (if h < 0 { h + 180 } else { h }, s)
}

/// The band masks (0/255) and the brightness plane of one region, each a
/// `CV_8UC1` image of the region's size; the buffers are reused.
#[derive(Default)]
pub struct BandMasks {
    /// Indexed like the bands given to [`BandMasks::compute`].
    pub masks: [Mat; 3],
    /// The bounding box of each mask's pixels, in the region's
    /// coordinates; `None` when a mask is empty.
    pub lit: [Option<Rect>; 3],
    /// `max(B, G, R)`: HSV's value.
    pub value: Mat,
    /// The pixels' saturation (HSV S, 0–255) where they are bright enough
    /// for some band, else 0.
    pub saturation: Mat,
}

impl BandMasks {
    /// The masks and value plane of `rect` of a frame whose B G R pixels
    /// are `bgr`, `width` pixels a row without padding.
    pub fn compute(
        &mut self,
        bgr: &[u8],
        width: i32,
        rect: Rect,
        bands: &[HsvBand; 3],
    ) -> opencv::Result<()> {
        for m in self
            .masks
            .iter_mut()
            .chain([&mut self.value, &mut self.saturation])
        {
            if m.rows() != rect.height || m.cols() != rect.width || m.typ() != CV_8UC1 {
                *m = Mat::new_rows_cols_with_default(
                    rect.height,
                    rect.width,
                    CV_8UC1,
                    Scalar::all(0.0),
                )?;
            }
        }
        let t = tables();
        let (s_min, v_min) = super::colour::loosest(bands);
        let (s_min, v_min) = (i32::from(s_min), i32::from(v_min));
        let [m0, m1, m2] = &mut self.masks;
        let (m0, m1, m2) = (
            m0.data_bytes_mut()?,
            m1.data_bytes_mut()?,
            m2.data_bytes_mut()?,
        );
        let value = self.value.data_bytes_mut()?;
        let saturation = self.saturation.data_bytes_mut()?;
        // Per mask: x0, y0, x1, y1 (inclusive) of its pixels.
        let mut boxes = [[i32::MAX, i32::MAX, i32::MIN, i32::MIN]; 3];
        let (w, stride) = (rect.width as usize, width as usize * 3);
        for y in 0..rect.height as usize {
            let start = (rect.y as usize + y) * stride + rect.x as usize * 3;
            let row = &bgr[start..start + w * 3];
            let out = y * w..(y + 1) * w;
            let (r0, r1, r2) = (
                &mut m0[out.clone()],
                &mut m1[out.clone()],
                &mut m2[out.clone()],
            );
            let vrow = &mut value[out.clone()];
            let srow = &mut saturation[out];
            for (x, px) in row.chunks_exact(3).enumerate() {
                let (b, g, r) = (i32::from(px[0]), i32::from(px[1]), i32::from(px[2]));
                let (v, vmin) = (b.max(g).max(r), b.min(g).min(r));
                vrow[x] = v as u8;
                let mut hit = [0u8; 3];
                srow[x] = 0;
                if v >= v_min {
                    let (h, s) = hue_sat(t, [b, g, r], v, vmin);
                    srow[x] = s as u8;
                    if s >= s_min {
                        let hsv = [h as u8, s as u8, v as u8];
                        for (k, band) in bands.iter().enumerate() {
                            if band.passes(hsv) {
                                hit[k] = 255;
                                let (x, y) = (x as i32, y as i32);
                                let b = &mut boxes[k];
                                *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                            }
                        }
                    }
                }
                r0[x] = hit[0];
                r1[x] = hit[1];
                r2[x] = hit[2];
            }
        }
        self.lit = boxes.map(|[x0, y0, x1, y1]| {
            (x0 <= x1).then(|| Rect::new(x0, y0, x1 - x0 + 1, y1 - y0 + 1))
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::Vec3b;
    use opencv::imgproc;
    use paul_common::msg::Sphere;

    /// OpenCV's 8-bit HSV of one B G R pixel (hue 0–179).
    fn hsv([b, g, r]: [u8; 3]) -> [u8; 3] {
        let (b, g, r) = (i32::from(b), i32::from(g), i32::from(r));
        let (v, vmin) = (b.max(g).max(r), b.min(g).min(r));
        let (h, s) = hue_sat(tables(), [b, g, r], v, vmin);
        [h as u8, s as u8, v as u8]
    }

    /// Every one of the 2^24 B G R colours, as a 4096 × 4096 image.
    fn every_colour() -> Vec<u8> {
        let mut data = Vec::with_capacity(3 << 24);
        for c in 0u32..1 << 24 {
            data.extend_from_slice(&[(c >> 16) as u8, (c >> 8) as u8, c as u8]);
        }
        data
    }

    #[test]
    fn the_same_hsv_and_masks_as_opencv_for_every_colour() {
        let data = every_colour();
        let side = 4096;
        let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(side, side, &data).expect("mat");
        let mut cv_hsv = Mat::default();
        imgproc::cvt_color_def(&mat, &mut cv_hsv, imgproc::COLOR_BGR2HSV).expect("cvtColor");
        let cv_bytes = cv_hsv.data_bytes().expect("hsv bytes");
        let mismatch = data
            .chunks_exact(3)
            .zip(cv_bytes.chunks_exact(3))
            .find(|(px, cv)| hsv([px[0], px[1], px[2]]) != [cv[0], cv[1], cv[2]]);
        assert_eq!(mismatch, None, "BGR pixel, OpenCV's HSV");

        let bands = Sphere::ALL.map(HsvBand::default_for);
        let mut ours = BandMasks::default();
        ours.compute(&data, side, Rect::new(0, 0, side, side), &bands)
            .expect("masks");
        for (band, mask) in bands.iter().zip(&ours.masks) {
            let mut theirs = Mat::default();
            let mut scratch = [Mat::default(), Mat::default()];
            band.mask(&cv_hsv, &mut theirs, &mut scratch)
                .expect("inRange");
            let (a, b) = (
                mask.data_bytes().expect("ours"),
                theirs.data_bytes().expect("theirs"),
            );
            let first = a.iter().zip(b).position(|(x, y)| x != y);
            assert_eq!(first, None, "{band:?}: first differing colour");
        }
        let v = ours.value.data_bytes().expect("value");
        assert!(v
            .iter()
            .zip(cv_bytes.chunks_exact(3))
            .all(|(a, c)| *a == c[2]));
    }

    #[test]
    fn a_sub_region_reads_its_own_pixels() {
        // A 6 × 4 frame, green pixel at (4, 2); the region x 3..6, y 1..4.
        let mut data = vec![10u8; 6 * 4 * 3];
        let at = (2 * 6 + 4) * 3;
        data[at..at + 3].copy_from_slice(&[20, 240, 30]);
        let bands = Sphere::ALL.map(HsvBand::default_for);
        let mut m = BandMasks::default();
        m.compute(&data, 6, Rect::new(3, 1, 3, 3), &bands)
            .expect("masks");
        let green = m.masks[0].data_bytes().expect("green");
        assert_eq!(green, [0, 0, 0, 0, 255, 0, 0, 0, 0]);
        assert!(m.masks[1..]
            .iter()
            .all(|k| k.data_bytes().expect("mask").iter().all(|&b| b == 0)));
        assert_eq!(m.value.data_bytes().expect("value")[4], 240);
        assert_eq!(m.lit, [Some(Rect::new(1, 1, 1, 1)), None, None]);
    }
}
