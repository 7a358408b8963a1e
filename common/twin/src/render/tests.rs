//! Tests of the virtual cameras, and the helpers they share: an
//! OpenCV-style 8-bit HSV conversion and per-colour thresholds like the
//! camera service's detector uses.

mod board;
mod camera;
mod frames;

use super::{Frame, SphereColor};

/// OpenCV's 8-bit HSV of a BGR pixel: H in 0–179, S and V in 0–255.
pub fn hsv(bgr: [u8; 3]) -> [u8; 3] {
    let [b, g, r] = bgr.map(f64::from);
    let v = r.max(g).max(b);
    let min = r.min(g).min(b);
    let s = if v > 0.0 { 255.0 * (v - min) / v } else { 0.0 };
    let d = v - min;
    let h = if d == 0.0 {
        0.0
    } else if v == r {
        60.0 * (g - b) / d
    } else if v == g {
        120.0 + 60.0 * (b - r) / d
    } else {
        240.0 + 60.0 * (r - g) / d
    };
    let h = if h < 0.0 { h + 360.0 } else { h };
    [
        ((h / 2.0).round() as u8) % 180,
        s.round() as u8,
        v.round() as u8,
    ]
}

/// Whether a pixel passes `colour`'s threshold (red wraps at hue 0/180).
pub fn passes(colour: SphereColor, bgr: [u8; 3]) -> bool {
    let [h, s, v] = hsv(bgr);
    let hue_ok = match colour {
        SphereColor::Red => h <= 10 || h >= 170,
        SphereColor::Green => (45..=80).contains(&h),
        SphereColor::Blue => (100..=130).contains(&h),
    };
    hue_ok && s >= 120 && v >= 150
}

/// Pixels passing `colour`'s threshold within `radius` px of `centre`:
/// their count and centroid.
pub fn blob(
    frame: &Frame,
    colour: SphereColor,
    centre: [f64; 2],
    radius: f64,
) -> (usize, [f64; 2]) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    let x0 = (centre[0] - radius).floor().max(0.0) as u32;
    let y0 = (centre[1] - radius).floor().max(0.0) as u32;
    let x1 = ((centre[0] + radius).ceil() as u32).min(frame.width - 1);
    let y1 = ((centre[1] + radius).ceil() as u32).min(frame.height - 1);
    for y in y0..=y1 {
        for x in x0..=x1 {
            if passes(colour, frame.bgr(x, y)) {
                n += 1;
                sx += x as f64;
                sy += y as f64;
            }
        }
    }
    let c = if n > 0 {
        [sx / n as f64, sy / n as f64]
    } else {
        [f64::NAN; 2]
    };
    (n, c)
}

/// Pixels of the whole frame passing any sphere colour's threshold.
pub fn coloured_pixels(frame: &Frame) -> usize {
    frame
        .data
        .chunks_exact(3)
        .filter(|p| {
            SphereColor::ALL
                .iter()
                .any(|&c| passes(c, [p[0], p[1], p[2]]))
        })
        .count()
}

#[test]
fn hsv_matches_opencv_on_primaries() {
    assert_eq!(hsv([0, 0, 255]), [0, 255, 255]);
    assert_eq!(hsv([0, 255, 0]), [60, 255, 255]);
    assert_eq!(hsv([255, 0, 0]), [120, 255, 255]);
    assert_eq!(
        hsv([10, 0, 255])[0],
        179,
        "red just past magenta wraps to ~180"
    );
    assert_eq!(hsv([128, 128, 128])[1], 0);
}
