//! One colour's search in one HSV region: the band's mask, its connected
//! components, the plausible ones counted, the most circular one kept and
//! its centroid refined with the pixels' brightness as weights.

use opencv::core::{Mat, Rect, ToInputArray, Vec3b, CV_32S};
use opencv::imgproc;
use opencv::prelude::*;

use super::{DetectorParams, HsvBand};

/// Buffers reused from search to search.
#[derive(Default)]
pub struct Scratch {
    mask: Mat,
    ranges: [Mat; 2],
    labels: Mat,
    stats: Mat,
    centroids: Mat,
}

/// The best candidate of a search, in full-frame pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Found {
    pub u: f64,
    pub v: f64,
    pub radius_px: f64,
    pub score: f64,
    pub area_px: i32,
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

/// Searches `hsv` (the HSV pixels of `region` of a frame spanning `full`).
pub fn search(
    hsv: &(impl MatTraitConst + ToInputArray),
    region: Rect,
    full: Rect,
    band: HsvBand,
    p: &DetectorParams,
    s: &mut Scratch,
) -> opencv::Result<Search> {
    band.mask(hsv, &mut s.mask, &mut s.ranges)?;
    let n = imgproc::connected_components_with_stats(
        &s.mask,
        &mut s.labels,
        &mut s.stats,
        &mut s.centroids,
        8,
        CV_32S,
    )?;
    let mut candidates = 0u32;
    let mut best: Option<(i32, f64, [i32; 4])> = None;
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
            continue;
        }
        if best.is_none_or(|(_, b, _)| score > b) {
            best = Some((label, score, bbox));
        }
    }
    let Some((label, score, [x, y, w, h])) = best else {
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
    let mut peak = 0u8;
    for row in y..y + h {
        let labels = s.labels.at_row::<i32>(row)?;
        let pixels = hsv.at_row::<Vec3b>(row)?;
        for col in x as usize..(x + w) as usize {
            if labels[col] == label {
                peak = peak.max(pixels[col][2]);
            }
        }
    }
    let floor =
        f64::from(band.val_min) + p.weight_floor * f64::from(peak.saturating_sub(band.val_min));
    let (mut sw, mut sx, mut sy, mut area) = (0.0, 0.0, 0.0, 0i32);
    for row in y..y + h {
        let labels = s.labels.at_row::<i32>(row)?;
        let pixels = hsv.at_row::<Vec3b>(row)?;
        for col in x..x + w {
            let c = col as usize;
            if labels[c] == label {
                area += 1;
                let wgt = f64::from(pixels[c][2]) - floor;
                if wgt > 0.0 {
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
    let cut = (x == 0 && region.x > full.x)
        || (y == 0 && region.y > full.y)
        || (x + w == region.width && region.x + region.width < full.x + full.width)
        || (y + h == region.height && region.y + region.height < full.y + full.height);
    Ok(Search {
        best: Some(Found {
            u: f64::from(region.x) + sx / sw,
            v: f64::from(region.y) + sy / sw,
            radius_px: (f64::from(area) / std::f64::consts::PI).sqrt(),
            score,
            area_px: area,
        }),
        candidates,
        cut,
    })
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
