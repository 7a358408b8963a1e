//! Line noise for tests: replaces a fraction of the bytes crossing the pty
//! with random other bytes (a replaced byte may become a frame delimiter),
//! seeded so a failing run can be repeated.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Corrupts bytes at a given rate.
pub struct Corruptor {
    rate: f64,
    rng: ChaCha8Rng,
    corrupted: u64,
}

impl Corruptor {
    pub fn new(rate: f64, seed: u64) -> Self {
        Corruptor {
            rate: rate.clamp(0.0, 1.0),
            rng: ChaCha8Rng::seed_from_u64(seed),
            corrupted: 0,
        }
    }

    pub fn set_rate(&mut self, rate: f64) {
        self.rate = rate.clamp(0.0, 1.0);
    }

    /// Bytes corrupted so far.
    pub fn corrupted(&self) -> u64 {
        self.corrupted
    }

    /// Corrupts `bytes` in place.
    pub fn apply(&mut self, bytes: &mut [u8]) {
        if self.rate <= 0.0 {
            return;
        }
        for b in bytes {
            if self.rng.gen_bool(self.rate) {
                *b ^= self.rng.gen_range(1..=255u8);
                self.corrupted += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_is_about_right_and_every_hit_changes_the_byte() {
        let mut c = Corruptor::new(0.01, 7);
        let mut data = vec![0x55u8; 100_000];
        c.apply(&mut data);
        let changed = data.iter().filter(|&&b| b != 0x55).count() as u64;
        assert_eq!(changed, c.corrupted());
        assert!((700..1300).contains(&changed), "{changed}");
        let mut clean = Corruptor::new(0.0, 7);
        let mut d = vec![1u8; 100];
        clean.apply(&mut d);
        assert!(d.iter().all(|&b| b == 1));
    }
}
