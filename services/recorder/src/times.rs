//! Random inflation times under the paper's rules (§4.3): below `t_max_ms`,
//! at most `per_segment` bladders of a segment inflated. The vector of index
//! `i` depends only on the seed and `i` (its own random stream), so a resumed
//! campaign measures exactly the vectors the first run would have.

use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How a campaign draws its time vectors.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeRules {
    pub segments: usize,
    pub bladders_per_segment: usize,
    pub per_segment: usize,
    pub t_max_ms: f64,
}

/// The time vector of index `index`, ms, one per channel.
pub fn times_for(rules: &TimeRules, seed: u64, index: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(index);
    let b = rules.bladders_per_segment;
    let per = rules.per_segment.min(b);
    let mut times = vec![0.0; rules.segments * b];
    for s in 0..rules.segments {
        for k in sample(&mut rng, b, per) {
            // Whole milliseconds, as the bench runs them.
            times[s * b + k] = rng.gen_range(0.0..rules.t_max_ms).floor();
        }
    }
    times
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: TimeRules = TimeRules {
        segments: 3,
        bladders_per_segment: 3,
        per_segment: 2,
        t_max_ms: 1000.0,
    };

    #[test]
    fn vectors_follow_the_papers_rules() {
        for i in 0..500 {
            let t = times_for(&RULES, 7, i);
            assert_eq!(t.len(), 9);
            assert!(t.iter().all(|&x| (0.0..1000.0).contains(&x)));
            for seg in t.chunks(3) {
                assert!(seg.iter().filter(|&&x| x > 0.0).count() <= 2, "{t:?}");
            }
        }
    }

    #[test]
    fn a_vector_depends_on_seed_and_index_only() {
        assert_eq!(times_for(&RULES, 7, 42), times_for(&RULES, 7, 42));
        assert_ne!(times_for(&RULES, 7, 42), times_for(&RULES, 7, 43));
        assert_ne!(times_for(&RULES, 7, 42), times_for(&RULES, 8, 42));
    }
}
