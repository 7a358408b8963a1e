//! Inflation times under the paper's rules (§4.3): below `t_max_ms`, at most
//! `per_segment` bladders of a segment inflated. Uniform ones: the vector of
//! index `i` depends only on the seed and `i` (its own random stream), so a
//! resumed campaign measures exactly the vectors the first run would have.
//! Vectors from elsewhere (the solver's suggestions) are checked against the
//! same rules.

use paul_common::RigConfig;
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

impl TimeRules {
    /// The paper's arm and rules: three segments of three bladders, at most
    /// two of a segment inflated, below 1000 ms.
    pub const PAPER: TimeRules = TimeRules {
        segments: 3,
        bladders_per_segment: 3,
        per_segment: 2,
        t_max_ms: 1000.0,
    };

    /// The paper's rules on `rig`: every segment, below its `t_max_ms`, at
    /// most `max_inflated_per_segment` bladders of a segment inflated.
    pub fn of_rig(rig: &RigConfig) -> TimeRules {
        TimeRules {
            segments: rig.arm.segments,
            bladders_per_segment: rig.arm.bladders_per_segment,
            per_segment: rig.safety.max_inflated_per_segment,
            t_max_ms: rig.rig.t_max_ms,
        }
    }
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

/// `times` (ms) checked against `rules` and rounded down to whole
/// milliseconds, or what breaks them.
pub fn within_rules(rules: &TimeRules, times: &[f64]) -> Result<Vec<f64>, String> {
    let channels = rules.segments * rules.bladders_per_segment;
    if times.len() != channels {
        return Err(format!("{} times, expected {channels}", times.len()));
    }
    if let Some(t) = times
        .iter()
        .find(|t| !(t.is_finite() && (0.0..rules.t_max_ms).contains(*t)))
    {
        return Err(format!("time {t} ms is outside 0..{} ms", rules.t_max_ms));
    }
    let times: Vec<f64> = times.iter().map(|t| t.floor()).collect();
    for (s, seg) in times.chunks(rules.bladders_per_segment).enumerate() {
        let inflated = seg.iter().filter(|&&t| t > 0.0).count();
        if inflated > rules.per_segment {
            return Err(format!(
                "segment {s} inflates {inflated} bladders, at most {} allowed",
                rules.per_segment
            ));
        }
    }
    Ok(times)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: TimeRules = TimeRules::PAPER;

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
    fn vectors_from_elsewhere_are_checked_against_the_rules() {
        let ok = [0.0, 10.7, 500.2, 0.0, 0.0, 999.9, 1.0, 0.0, 2.0];
        assert_eq!(
            within_rules(&RULES, &ok),
            Ok(vec![0.0, 10.0, 500.0, 0.0, 0.0, 999.0, 1.0, 0.0, 2.0])
        );
        let three = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let err = within_rules(&RULES, &three).expect_err("three in segment 0");
        assert!(err.contains("segment 0 inflates 3"), "{err}");
        for bad in [1000.0, -1.0, f64::NAN] {
            let mut t = ok;
            t[1] = bad;
            let err = within_rules(&RULES, &t).expect_err("out of range");
            assert!(err.contains("outside 0..1000"), "{err}");
        }
        assert!(within_rules(&RULES, &ok[..8]).is_err());
    }

    #[test]
    fn a_vector_depends_on_seed_and_index_only() {
        assert_eq!(times_for(&RULES, 7, 42), times_for(&RULES, 7, 42));
        assert_ne!(times_for(&RULES, 7, 42), times_for(&RULES, 7, 43));
        assert_ne!(times_for(&RULES, 7, 42), times_for(&RULES, 8, 42));
    }
}
