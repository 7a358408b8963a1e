//! One bladder's air: fill in ms-equivalents driven by its valve mode.
//!
//! Inflation flow is constant once the valve is open (the 1.2 bar supply into
//! a bladder near atmospheric pressure is choked), after a first-order rise
//! when the valve opens; bladders inflated at once share the supply line;
//! exhaust runs `deflation_factor` times slower, its path being that much
//! less conductive (so its rise is that much slower too, and exhausting
//! `D·t` undoes inflating `t` exactly); a bladder filled past the
//! burst limit ruptures and leaks from then on; a puncture or a slow leak can
//! be injected at run time.

use paul_common::config::SimParams;
use rand::Rng;
use rand_distr::{Distribution, Normal};

use super::ChannelMode;

/// Fraction of a lone bladder's flow each of `n` bladders gets when inflated
/// together: the shared supply line (conductance `1/ρ` of a valve's) in series
/// with `n` parallel valves, linearised: `(1+ρ)/(1+nρ)`.
pub fn parallel_share(n: usize, conductance_ratio: f64) -> f64 {
    if n <= 1 {
        1.0
    } else {
        (1.0 + conductance_ratio) / (1.0 + n as f64 * conductance_ratio)
    }
}

/// The valve's flow, relative to fully open, `t_ms` after it switched: a
/// first-order rise with time constant `tau_ms` (valve response and tube).
pub fn rise(t_ms: f64, tau_ms: f64) -> f64 {
    if tau_ms > 0.0 && t_ms < 40.0 * tau_ms {
        1.0 - (-t_ms / tau_ms).exp()
    } else {
        1.0
    }
}

/// The air state of one bladder.
#[derive(Debug, Clone)]
pub struct Bladder {
    fill_ms: f64,
    mode: ChannelMode,
    /// Time since the valve last changed mode, ms.
    open_ms: f64,
    /// Flow multiplier of the current valve opening (repeatability noise).
    flow_factor: f64,
    ruptured: bool,
    punctured: bool,
    slow_leak_per_s: f64,
}

impl Default for Bladder {
    fn default() -> Self {
        Self {
            fill_ms: 0.0,
            mode: ChannelMode::Hold,
            open_ms: 0.0,
            flow_factor: 1.0,
            ruptured: false,
            punctured: false,
            slow_leak_per_s: 0.0,
        }
    }
}

impl Bladder {
    /// Air in the bladder, ms-equivalents.
    pub fn fill_ms(&self) -> f64 {
        self.fill_ms
    }

    /// Whether the bladder burst or was punctured (it leaks fast from then on).
    pub fn is_punctured(&self) -> bool {
        self.ruptured || self.punctured
    }

    /// Whether it burst from over-inflation (as opposed to an injected puncture).
    pub fn is_ruptured(&self) -> bool {
        self.ruptured
    }

    /// Current valve mode.
    pub fn mode(&self) -> ChannelMode {
        self.mode
    }

    /// Punctures the bladder (a fault injected at run time).
    pub fn puncture(&mut self) {
        self.punctured = true;
    }

    /// Starts (or with 0, stops) a slow leak of `per_s` of the air per second.
    pub fn set_slow_leak(&mut self, per_s: f64) {
        self.slow_leak_per_s = per_s.max(0.0);
    }

    /// Sets the valve mode; a new opening draws its flow noise.
    pub fn set_mode<R: Rng>(&mut self, mode: ChannelMode, p: &SimParams, rng: &mut R) {
        if mode == self.mode {
            return;
        }
        self.mode = mode;
        self.open_ms = 0.0;
        self.flow_factor = if mode == ChannelMode::Hold || p.flow_noise == 0.0 {
            1.0
        } else {
            let n = Normal::new(1.0, p.flow_noise).expect("flow_noise validated finite");
            n.sample(rng).clamp(0.5, 1.5)
        };
    }

    /// Integrates `dt_ms`; `share` is this bladder's fraction of a lone
    /// bladder's inflation flow ([`parallel_share`]).
    pub fn step(&mut self, dt_ms: f64, share: f64, p: &SimParams) {
        let mid = self.open_ms + 0.5 * dt_ms;
        match self.mode {
            ChannelMode::Inflate => {
                self.fill_ms += dt_ms * share * rise(mid, p.valve_flow_rise_ms) * self.flow_factor;
            }
            ChannelMode::Exhaust if self.fill_ms > 0.0 => {
                let out =
                    dt_ms * rise(mid, p.valve_flow_rise_ms * p.deflation_factor) * self.flow_factor
                        / p.deflation_factor;
                self.fill_ms = (self.fill_ms - out).max(0.0);
            }
            ChannelMode::Exhaust | ChannelMode::Hold => {}
        }
        self.open_ms += dt_ms;
        let leak = if self.is_punctured() {
            p.puncture_leak_per_s
        } else {
            0.0
        } + self.slow_leak_per_s;
        if leak > 0.0 {
            self.fill_ms *= (-leak * dt_ms * 1e-3).exp();
        }
        if self.fill_ms > p.burst_limit_ms {
            self.ruptured = true;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn quiet() -> SimParams {
        SimParams {
            flow_noise: 0.0,
            ..SimParams::default()
        }
    }

    fn run(b: &mut Bladder, mode: ChannelMode, ms: usize, share: f64, p: &SimParams) {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        b.set_mode(mode, p, &mut rng);
        for _ in 0..ms {
            b.step(1.0, share, p);
        }
    }

    #[test]
    fn an_opening_loses_the_valve_rise_then_fills_at_one_per_ms() {
        let p = quiet();
        let mut b = Bladder::default();
        run(&mut b, ChannelMode::Inflate, 500, 1.0, &p);
        let f500 = b.fill_ms();
        assert!(
            (f500 - (500.0 - p.valve_flow_rise_ms)).abs() < 1.0,
            "{f500}"
        );
    }

    #[test]
    fn parallel_share_is_less_than_one() {
        assert_eq!(parallel_share(1, 0.75), 1.0);
        assert!((parallel_share(2, 0.75) - 0.7).abs() < 1e-12);
        assert!(parallel_share(3, 0.75) < parallel_share(2, 0.75));
    }

    #[test]
    fn exhaust_is_slower_and_stops_at_zero() {
        let p = quiet();
        let mut b = Bladder::default();
        run(&mut b, ChannelMode::Inflate, 300, 1.0, &p);
        let f = b.fill_ms();
        run(&mut b, ChannelMode::Exhaust, 400, 1.0, &p);
        let out = (400.0 - p.valve_flow_rise_ms * p.deflation_factor) / p.deflation_factor;
        assert!(
            (f - b.fill_ms() - out).abs() < 0.5,
            "{} {out}",
            f - b.fill_ms()
        );
        run(&mut b, ChannelMode::Exhaust, 1000, 1.0, &p);
        assert_eq!(b.fill_ms(), 0.0);
    }

    #[test]
    fn slow_leak_loses_air_while_holding() {
        let p = quiet();
        let mut b = Bladder::default();
        run(&mut b, ChannelMode::Inflate, 400, 1.0, &p);
        let f = b.fill_ms();
        b.set_slow_leak(0.1);
        run(&mut b, ChannelMode::Hold, 1000, 1.0, &p);
        assert!((b.fill_ms() - f * (-0.1f64).exp()).abs() < 1e-6);
        assert!(!b.is_punctured());
    }
}
