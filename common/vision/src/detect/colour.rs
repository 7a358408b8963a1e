//! The HSV band of each beacon colour (OpenCV's 8-bit HSV: hue 0–179,
//! saturation and value 0–255). Red straddles hue 0/180, so its band is two
//! ranges joined.

use opencv::core::{self, Mat, Scalar};

use paul_common::msg::Sphere;

/// Thresholds of one colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HsvBand {
    /// Lowest hue, inclusive (0–179). Above `hue_hi` for a band that wraps.
    pub hue_lo: u8,
    /// Highest hue, inclusive (0–179).
    pub hue_hi: u8,
    /// Lowest saturation, inclusive.
    pub sat_min: u8,
    /// Lowest value (brightness), inclusive.
    pub val_min: u8,
}

impl HsvBand {
    /// The default band of `colour`: wide enough for LEDs dimmed to 30 %,
    /// tight enough that the grey arm, the aluminium frame and the lab
    /// behind never pass.
    pub fn default_for(colour: Sphere) -> HsvBand {
        let (hue_lo, hue_hi) = match colour {
            Sphere::Red => (168, 12),
            Sphere::Green => (42, 85),
            Sphere::Blue => (98, 132),
        };
        HsvBand {
            hue_lo,
            hue_hi,
            sat_min: 90,
            val_min: 90,
        }
    }

    /// Whether the hue band wraps around 0/180 (red).
    pub fn wraps(&self) -> bool {
        self.hue_lo > self.hue_hi
    }

    /// Whether one HSV pixel passes (the same test as [`HsvBand::mask`]).
    pub fn passes(&self, hsv: [u8; 3]) -> bool {
        let [h, s, v] = hsv;
        let hue_ok = if self.wraps() {
            h >= self.hue_lo || h <= self.hue_hi
        } else {
            (self.hue_lo..=self.hue_hi).contains(&h)
        };
        hue_ok && s >= self.sat_min && v >= self.val_min
    }

    /// The binary mask (0/255, `CV_8UC1`) of the pixels of `hsv` in the band;
    /// `scratch` holds the two ranges of a wrapping band before they are joined.
    pub fn mask(
        &self,
        hsv: &impl core::ToInputArray,
        out: &mut Mat,
        scratch: &mut [Mat; 2],
    ) -> opencv::Result<()> {
        let (s, v) = (f64::from(self.sat_min), f64::from(self.val_min));
        let lo = |h: u8| Scalar::new(f64::from(h), s, v, 0.0);
        let hi = |h: f64| Scalar::new(h, 255.0, 255.0, 0.0);
        if self.wraps() {
            let [a, b] = scratch;
            core::in_range(hsv, &lo(self.hue_lo), &hi(180.0), a)?;
            core::in_range(hsv, &lo(0), &hi(f64::from(self.hue_hi)), b)?;
            core::bitwise_or(a, b, out, &core::no_array())
        } else {
            core::in_range(hsv, &lo(self.hue_lo), &hi(f64::from(self.hue_hi)), out)
        }
    }
}

/// The loosest thresholds of `bands`: the lowest `(sat_min, val_min)`, which
/// every pixel passing some band passes.
pub fn loosest(bands: &[HsvBand]) -> (u8, u8) {
    let min = |f: fn(&HsvBand) -> u8| bands.iter().map(f).min().unwrap_or(0);
    (min(|b| b.sat_min), min(|b| b.val_min))
}

/// The three bands, indexed like [`Sphere::ALL`].
pub fn default_bands() -> [HsvBand; 3] {
    Sphere::ALL.map(HsvBand::default_for)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn red_wraps_and_the_others_do_not() {
        let red = HsvBand::default_for(Sphere::Red);
        assert!(red.wraps());
        assert!(red.passes([2, 200, 200]));
        assert!(red.passes([178, 200, 200]));
        assert!(!red.passes([60, 200, 200]));
        let green = HsvBand::default_for(Sphere::Green);
        assert!(!green.wraps());
        assert!(green.passes([60, 200, 200]));
        assert!(!green.passes([60, 20, 200]), "grey is not green");
        assert!(!green.passes([60, 200, 40]), "dark is not green");
    }
}
