//! The emulated bench's millisecond clock: derived from the monotonic clock,
//! scaled, so ticks are exact on average however late the thread wakes, and
//! a simulated rig can run faster than real time. When the bench thread falls
//! far behind (a loaded machine), the clock slips instead of jumping: the
//! simulation runs slower for a moment rather than living through a silence
//! of the host that never happened.

use std::time::{Duration, Instant};

/// Simulated milliseconds since the bench booted.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    start: Instant,
    scale: f64,
}

impl SimClock {
    /// A clock starting now; `scale` simulated seconds pass per real second.
    pub fn new(scale: f64) -> Self {
        SimClock {
            start: Instant::now(),
            scale,
        }
    }

    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Whole simulated ms elapsed at `at`.
    pub fn ms_at(&self, at: Instant) -> u64 {
        let real = at.saturating_duration_since(self.start).as_secs_f64();
        (real * self.scale * 1000.0).floor() as u64
    }

    /// Whole simulated ms elapsed now.
    pub fn now_ms(&self) -> u64 {
        self.ms_at(Instant::now())
    }

    /// Moves the clock back by `ms` simulated milliseconds (time slips).
    pub fn slip(&mut self, ms: u64) {
        self.start += Duration::from_secs_f64(ms as f64 / 1000.0 / self.scale);
    }

    /// The real instant simulated ms `ms` begins.
    pub fn instant_of(&self, ms: u64) -> Instant {
        self.start + Duration::from_secs_f64(ms as f64 / 1000.0 / self.scale)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_ms_and_instants_agree() {
        let c = SimClock::new(10.0);
        let t = c.instant_of(1234);
        assert_eq!(c.ms_at(t + Duration::from_micros(1)), 1234);
        assert_eq!(c.ms_at(c.instant_of(0)), 0);
        let real = c.instant_of(1000) - c.instant_of(0);
        assert!((real.as_secs_f64() - 0.1).abs() < 1e-9);
    }

    #[test]
    fn a_slip_moves_simulated_time_back() {
        let mut c = SimClock::new(10.0);
        let at = c.instant_of(5000);
        c.slip(2000);
        assert_eq!(c.ms_at(at + Duration::from_micros(1)), 3000);
    }
}
