//! A rate cap: lets a message through once per period on a fixed schedule
//! (the next slot is a period after the last slot, not after the last
//! message), so a faster input comes out at the cap's rate on average rather
//! than at a whole multiple of its own period. Plain and deterministic (the
//! caller passes the clock).

/// Slots behind the schedule that are still caught up (input that comes in
/// bursts, as zenoh batches it); further behind, the schedule starts over.
const CATCH_UP: u64 = 3;

/// Lets at most one message through per `period_ns` on average.
#[derive(Debug, Clone)]
pub struct Throttle {
    period_ns: u64,
    /// The next slot's start.
    next_ns: Option<u64>,
}

impl Throttle {
    /// A cap at `hz` messages a second.
    pub fn per_second(hz: f64) -> Self {
        Self {
            period_ns: (1e9 / hz.max(1e-3)) as u64,
            next_ns: None,
        }
    }

    /// Whether a message at `now_ns` goes through (and if so, it takes the
    /// slot). Behind by more than [`CATCH_UP`] periods (a quiet input), or a
    /// clock that went back, starts the schedule over from `now_ns`.
    pub fn ready(&mut self, now_ns: u64) -> bool {
        let p = self.period_ns;
        match self.next_ns {
            Some(next) if now_ns < next && now_ns + p >= next => false,
            Some(next) if now_ns >= next && now_ns < next + CATCH_UP * p => {
                self.next_ns = Some(next + p);
                true
            }
            _ => {
                self.next_ns = Some(now_ns + p);
                true
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caps_the_rate() {
        let mut t = Throttle::per_second(30.0);
        // 125 Hz in for four seconds: 30 a second out (8 ms steps, 33.3 ms
        // period), not 25 (every fifth).
        let passed = (0..500).filter(|i| t.ready(i * 8_000_000)).count();
        assert!((119..=121).contains(&passed), "{passed}");
    }

    #[test]
    fn bursts_are_caught_up() {
        let mut t = Throttle::per_second(30.0);
        // 125 Hz arriving in bursts of five every 40 ms: still 30 a second.
        let stamps = (0..500u64).map(|i| (i / 5) * 40_000_000 + (i % 5) * 1_000);
        let passed = stamps.filter(|s| t.ready(*s)).count();
        assert!((118..=122).contains(&passed), "{passed}");
    }

    #[test]
    fn the_first_message_and_a_clock_going_back_pass() {
        let mut t = Throttle::per_second(1.0);
        assert!(t.ready(5_000_000_000));
        assert!(!t.ready(5_500_000_000));
        assert!(t.ready(1));
        assert!(t.ready(1_000_000_001));
    }
}
