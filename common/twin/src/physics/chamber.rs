//! Fill → chamber elongation: a saturating curve behind a play (backlash)
//! operator.
//!
//! The play operator keeps an internal "effective fill" `y` within `±r` of the
//! actual fill `x`: `y ← clamp(y, x − r, x + r)`. The wall follows rising air
//! only once it has taken up the play, and stays put on the way back until the
//! play is crossed the other way, so inflate-then-exhaust does not retrace
//! (§4.3). The half-width `r` grows with fill, `r(x) = r₀ (1 − e^(−x/f_s))`,
//! so an empty bladder forgets its history: the paper returns the arm to zero
//! between samples for exactly that reason. Elongation is then
//! `g · e_max · (1 − e^(−y/f_s))` with a per-bladder gain `g`.
//!
//! A rate-independent play cannot by itself make two inflations in the same
//! direction differ from one long inflation (its output only depends on the
//! input's extremes); that part of §4.3 comes from the valve opening transient
//! in [`super::bladder`].

use paul_common::config::SimParams;

/// The play state and gain of one chamber.
#[derive(Debug, Clone)]
pub struct Chamber {
    effective_fill_ms: f64,
    gain: f64,
}

impl Chamber {
    /// A chamber at rest with elongation gain `gain` (1 = nominal).
    pub fn new(gain: f64) -> Self {
        Self {
            effective_fill_ms: 0.0,
            gain,
        }
    }

    /// The play's half-width at fill `x`, ms-eq.
    pub fn play_width(x: f64, p: &SimParams) -> f64 {
        p.chamber_play_ms * (1.0 - (-x.max(0.0) / p.fill_saturation_ms).exp())
    }

    /// Moves the play operator to the bladder's new fill.
    pub fn update(&mut self, fill_ms: f64, p: &SimParams) {
        let r = Self::play_width(fill_ms, p);
        self.effective_fill_ms = self
            .effective_fill_ms
            .clamp(fill_ms - r, fill_ms + r)
            .max(0.0);
    }

    /// The fill the wall currently responds to, ms-eq.
    pub fn effective_fill_ms(&self) -> f64 {
        self.effective_fill_ms
    }

    /// Elongation of the chamber beyond its rest length, mm.
    pub fn elongation_mm(&self, p: &SimParams) -> f64 {
        self.gain
            * p.elongation_max_mm
            * (1.0 - (-self.effective_fill_ms / p.fill_saturation_ms).exp())
    }

    /// This chamber's elongation gain.
    pub fn gain(&self) -> f64 {
        self.gain
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sweep(c: &mut Chamber, from: f64, to: f64, p: &SimParams) {
        let n = 1000;
        for i in 0..=n {
            c.update(from + (to - from) * i as f64 / n as f64, p);
        }
    }

    #[test]
    fn elongation_saturates() {
        let p = SimParams::default();
        let mut c = Chamber::new(1.0);
        let mut last = 0.0;
        let mut last_gain = f64::INFINITY;
        for f in (100..=1500).step_by(100) {
            sweep(&mut c, f as f64 - 100.0, f as f64, &p);
            let e = c.elongation_mm(&p);
            assert!(e > last, "monotone");
            assert!(e - last < last_gain, "increments shrink");
            last_gain = e - last;
            last = e;
        }
        assert!(last < p.elongation_max_mm);
    }

    #[test]
    fn going_down_does_not_retrace_going_up() {
        let p = SimParams::default();
        let mut up = Chamber::new(1.0);
        sweep(&mut up, 0.0, 300.0, &p);
        let mut down = Chamber::new(1.0);
        sweep(&mut down, 0.0, 600.0, &p);
        sweep(&mut down, 600.0, 300.0, &p);
        let r = Chamber::play_width(300.0, &p);
        assert!((down.effective_fill_ms() - up.effective_fill_ms() - 2.0 * r).abs() < 1e-6);
        assert!(down.elongation_mm(&p) > up.elongation_mm(&p));
    }

    #[test]
    fn empty_chamber_forgets() {
        let p = SimParams::default();
        let mut c = Chamber::new(1.0);
        sweep(&mut c, 0.0, 800.0, &p);
        sweep(&mut c, 800.0, 0.0, &p);
        assert_eq!(c.elongation_mm(&p), 0.0);
    }
}
