//! Per-channel fill estimate in exact integer units.
//!
//! One ms-eq is `D` units, `D` being the deflation factor in thousandths
//! (1450 for 1.45). A millisecond of inflation adds `D` units (1 ms-eq); a
//! millisecond of exhaust removes 1000 units (1/factor ms-eq). No rounding
//! ever happens while the factor stays the same.
//!
//! Every millisecond an inflate valve is open counts as a full-flow
//! millisecond, however many channels inflate at once: with bladders
//! filling together the supply is shared, so each gets at most full flow
//! and the estimate stays at or above the true fill.

use paul_protocol::{Fill, Limits, MAX_CHANNELS};

#[derive(Debug, Clone, Copy)]
pub(crate) struct Fills {
    units: [u32; MAX_CHANNELS],
    /// The deflation factor the units are scaled by.
    per_ms_eq: u32,
}

impl Fills {
    /// Every channel empty, except the first `full` ones at their budget.
    pub(crate) fn new(limits: &Limits, full: usize) -> Self {
        let per_ms_eq = u32::from(limits.deflation_milli);
        let units = core::array::from_fn(|c| {
            if c < full {
                u32::from(limits.budget_ms[c]) * per_ms_eq
            } else {
                0
            }
        });
        Fills { units, per_ms_eq }
    }

    /// Units per ms-eq.
    pub(crate) fn per_ms_eq(&self) -> u32 {
        self.per_ms_eq
    }

    /// The raw estimate of channel `c`, in units.
    pub(crate) fn units(&self, c: usize) -> u32 {
        self.units[c]
    }

    /// One millisecond of inflation.
    pub(crate) fn inflate_1ms(&mut self, c: usize) {
        self.units[c] += self.per_ms_eq;
    }

    /// One millisecond of exhaust; never below zero.
    pub(crate) fn exhaust_1ms(&mut self, c: usize) {
        self.units[c] = self.units[c].saturating_sub(1000);
    }

    /// The estimate for reporting, in tenths of ms-eq, rounded up.
    pub(crate) fn report(&self, c: usize) -> Fill {
        let tenths = (u64::from(self.units[c]) * 10).div_ceil(u64::from(self.per_ms_eq));
        Fill(u16::try_from(tenths).unwrap_or(u16::MAX))
    }

    /// The estimates re-expressed for a new deflation factor (same ms-eq,
    /// rounded up), without changing `self`.
    pub(crate) fn rescaled(&self, deflation_milli: u16) -> Fills {
        let new = u64::from(deflation_milli);
        let old = u64::from(self.per_ms_eq);
        let units = self
            .units
            .map(|u| u32::try_from((u64::from(u) * new).div_ceil(old)).unwrap_or(u32::MAX));
        Fills {
            units,
            per_ms_eq: u32::from(deflation_milli),
        }
    }

    #[cfg(test)]
    pub(crate) fn set_units(&mut self, c: usize, units: u32) {
        self.units[c] = units;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inflate_exhaust_symmetry_with_factor() {
        let mut f = Fills::new(&Limits::default(), 0);
        for _ in 0..100 {
            f.inflate_1ms(0);
        }
        assert_eq!(f.report(0), Fill(1000));
        for _ in 0..145 {
            f.exhaust_1ms(0);
        }
        assert_eq!(f.units(0), 0);
        f.exhaust_1ms(0);
        assert_eq!(f.units(0), 0);
    }

    #[test]
    fn rescale_keeps_ms_eq() {
        let mut f = Fills::new(&Limits::default(), 0);
        for _ in 0..300 {
            f.inflate_1ms(2);
        }
        let g = f.rescaled(2000);
        assert_eq!(g.report(2), Fill(3000));
        assert_eq!(g.units(2), 300 * 2000);
    }

    #[test]
    fn full_at_boot() {
        let f = Fills::new(&Limits::uniform(800), 9);
        assert_eq!(f.report(8), Fill(8000));
        assert_eq!(f.report(9), Fill(0));
    }
}
