//! `<ns>/solver/suggest`: the next time vectors worth measuring.
//!
//! The region the user cares about is the whole workspace under the paper's
//! rules, drawn uniformly (what campaigns and held-out evaluations sample):
//! 27 bladder patterns (which bladder of each segment stays at zero), equally
//! likely, the six inflated times uniform below `t_max`. The suggestions fill
//! that region evenly, given what the table already holds:
//! - *Stratified over the patterns*: each pick goes to the pattern the table
//!   and the picks so far hold fewest samples of, so that together they are
//!   as even over the 27 patterns as the count allows.
//! - *Space-filling within a pattern*: candidates are a randomly shifted
//!   Halton sequence over its six inflated times; picks are greedy max-min,
//!   each the candidate farthest from every table sample and earlier pick in
//!   the `default` model's length-scaled time space (the directions the pose
//!   is sensitive to count more). Holes the table left are filled first.
//!
//! Measured (`examples/figures.rs adaptive`: 300 uniform samples, then rounds
//! of 150 to 1 200, FK `default` error on 300 uniform held-out samples, seeds
//! 0, 1, 2): 0.941× the error of 1 200 uniform samples (0.930, 0.968,
//! 0.924); against the noise-free physics 0.894× (0.900, 0.892, 0.889); the
//! paper's look-up on the same two tables 0.855× (0.808, 0.888, 0.870). It
//! takes milliseconds. From 100 uniform samples in rounds of 100: 0.929×
//! (0.916, 0.959, 0.913). In the same run, with the same model, greedy
//! integrated-variance reduction (ALC: 2 000 candidates, 600 reference
//! points) gave 0.933× (0.911, 0.985, 0.902) at about a second a request,
//! and centroidal Voronoi picks (Lloyd's iterations per pattern, the table
//! fixed) 1.073× on seed 0: they keep away from `t_max`, where the error is
//! largest (`figures -- diag`, against the noise-free physics: the held-out
//! quarter with a time above 954 ms errs 2.29 mm, the quarter with every
//! time below 801 ms 1.30 mm).
//! With the rise from the likelihood alone, candidates drawn denser near 0
//! and `t_max` gave 1.007×. With no valve rise in the model, ALC gave 0.959×
//! and draws around the largest leave-one-out errors 1.008×.
//!
//! The target of 0.8× is not reached (`figures -- floor`, seed 0):
//! - *The measurement floor.* A repeat of the same times lies 1.40 mm (mean)
//!   from the mean pose. The 1 200-uniform model errs 2.36 mm against
//!   measured poses, 1.78 mm against the noise-free physics. So a measured
//!   error falls by less than the model's own.
//! - *What 0.8× takes.* The model's own error at about 0.65×. 2 400 uniform
//!   samples give 0.793× measured (0.65× noise-free), 4 800 0.698× and
//!   9 600 0.646× (projected on 2 000 rows). So 0.8× needs a design worth
//!   about twice as many uniform samples; the designs here are worth about
//!   1.2×.
//!
//! With too few samples for a model: uniform draws; while the model of
//! enough samples is being fitted: `unavailable` (retry shortly).

use paul_common::msg::{ErrorKind, ErrorReply, SuggestReply, SuggestRequest};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gp::Gp;
use crate::gp_fit::sq;
use crate::table::TimesIndex;
use crate::table::{Times, CHANNELS, PER_SEGMENT, SEGMENTS};
use crate::Solver;

/// The label of the adaptive strategy in replies (`uniform` with no model).
pub const STRATEGY: &str = "stratified_maximin";
/// Most time vectors one request may ask for.
pub const MAX_COUNT: usize = 10_000;
/// Bladder patterns under the paper's rules (one bladder of each segment at zero).
const PATTERNS: usize = 27;
/// Halton bases of the six inflated times of a pattern.
const BASES: [u64; 2 * SEGMENTS] = [2, 3, 5, 7, 11, 13];

/// Knobs of the strategy (the defaults are what the service uses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuggestOptions {
    /// Candidates per pick of a pattern.
    pub pool_per_pick: usize,
    /// Fewest candidates of a pattern that gets picks.
    pub pool_min: usize,
}

impl Default for SuggestOptions {
    fn default() -> Self {
        Self {
            pool_per_pick: 10,
            pool_min: 64,
        }
    }
}

/// One random time vector under the paper's rules.
pub fn draw(rng: &mut impl Rng, t_max: f64) -> Times {
    let mut t = [0.0; CHANNELS];
    for s in 0..SEGMENTS {
        for b in sample(rng, PER_SEGMENT, 2) {
            t[s * PER_SEGMENT + b] = rng.gen_range(0.0..t_max);
        }
    }
    t
}

/// Answers a suggest request with the default strategy.
pub fn suggest(
    solver: &Solver,
    req: &SuggestRequest,
    seed: u64,
) -> Result<SuggestReply, ErrorReply> {
    suggest_with(solver, req, seed, &SuggestOptions::default())
}

/// Answers a suggest request with the strategy's knobs `opts`.
pub fn suggest_with(
    solver: &Solver,
    req: &SuggestRequest,
    seed: u64,
    opts: &SuggestOptions,
) -> Result<SuggestReply, ErrorReply> {
    if req.count == 0 || req.count > MAX_COUNT {
        return Err(ErrorReply::bad_request(format!(
            "field `count`: {} is outside 1..={MAX_COUNT}",
            req.count
        )));
    }
    let t_max = req.t_max_ms.unwrap_or(if solver.table().is_empty() {
        solver.cfg.t_max_ms
    } else {
        solver.table().t_max_ms()
    });
    if !(t_max.is_finite() && t_max > 0.0 && t_max <= solver.cfg.t_max_ms) {
        return Err(ErrorReply::bad_request(format!(
            "field `t_max_ms`: {t_max} is outside (0, {}] (the rig's t_max_ms)",
            solver.cfg.t_max_ms
        )));
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let Some(gp) = solver.model() else {
        if crate::solver::refit_due(solver.table().len(), 0) {
            // A model is being fitted: suggestions that ignore it would waste samples.
            return Err(ErrorReply::new(
                ErrorKind::Unavailable,
                "the `default` model is being fitted (suggestions follow it); retry shortly",
            ));
        }
        return Ok(SuggestReply {
            times_ms: (0..req.count)
                .map(|_| draw(&mut rng, t_max).to_vec())
                .collect(),
            strategy: "uniform".into(),
        });
    };
    Ok(SuggestReply {
        times_ms: stratified(solver, gp, t_max, req.count, opts, &mut rng),
        strategy: STRATEGY.into(),
    })
}

/// The pattern of `t` (`0..PATTERNS`: the zero bladder of each segment, base
/// 3), `None` off the paper's rules.
fn pattern_of(t: &Times) -> Option<usize> {
    let mut p = 0;
    for seg in t.chunks(PER_SEGMENT) {
        let mut zeros = (0..PER_SEGMENT).filter(|&b| seg[b] == 0.0);
        let (Some(z), None) = (zeros.next(), zeros.next()) else {
            return None;
        };
        p = p * PER_SEGMENT + z;
    }
    Some(p)
}

/// The `i`-th radical inverse in base `b`.
fn halton(mut i: u64, b: u64) -> f64 {
    let (mut f, mut r) = (1.0, 0.0);
    while i > 0 {
        f /= b as f64;
        r += f * (i % b) as f64;
        i /= b;
    }
    r
}

/// Picks per pattern: each of `count` to the pattern with the fewest of
/// `have` and the picks so far (ties at random).
fn quotas(have: &[usize; PATTERNS], count: usize, rng: &mut ChaCha8Rng) -> [usize; PATTERNS] {
    let mut quota = [0usize; PATTERNS];
    for _ in 0..count {
        let p = (0..PATTERNS)
            .min_by_key(|&p| (have[p] + quota[p], rng.gen::<u32>()))
            .unwrap_or(0);
        quota[p] += 1;
    }
    quota
}

/// The strategy (see the module doc): `count` vectors (ms).
fn stratified(
    solver: &Solver,
    gp: &Gp,
    t_max: f64,
    count: usize,
    opts: &SuggestOptions,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<f64>> {
    let mut have = [0usize; PATTERNS];
    for e in solver.table().entries() {
        if let Some(p) = pattern_of(&e.times_ms) {
            have[p] += 1;
        }
    }
    let quota = quotas(&have, count, rng);
    // Every table sample, then every pick, in the scaled space.
    let mut taken: Vec<Times> = solver
        .table()
        .entries()
        .iter()
        .map(|e| gp.scaled(&e.times_ms))
        .collect();
    let t_lo = f64::MIN_POSITIVE;
    let t_hi = t_max * (1.0 - f64::EPSILON);
    let mut out = Vec::with_capacity(count);
    for (p, &q) in quota.iter().enumerate() {
        if q == 0 {
            continue;
        }
        let zero = [p / 9, (p / 3) % 3, p % 3];
        let shift: [f64; 2 * SEGMENTS] = std::array::from_fn(|_| rng.gen());
        let start: u64 = rng.gen_range(0..1 << 20);
        let n = (opts.pool_per_pick * q).max(opts.pool_min).max(q);
        let pool: Vec<Times> = (0..n as u64)
            .map(|i| {
                let mut t = [0.0; CHANNELS];
                let mut d = 0;
                for (s, &z) in zero.iter().enumerate() {
                    for b in (0..PER_SEGMENT).filter(|&b| b != z) {
                        let h = (halton(start + i + 1, BASES[d]) + shift[d]).fract();
                        t[s * PER_SEGMENT + b] = (h * t_max).clamp(t_lo, t_hi);
                        d += 1;
                    }
                }
                t
            })
            .collect();
        let z: Vec<Times> = pool.iter().map(|t| gp.scaled(t)).collect();
        let index = TimesIndex::from_points(&taken);
        let mut dmin: Vec<f64> = z
            .iter()
            .map(|u| index.nearest(u, 1).first().map_or(f64::INFINITY, |n| n.1))
            .collect();
        for _ in 0..q {
            let best = (0..n)
                .filter(|&c| dmin[c] > 0.0)
                .max_by(|&a, &b| dmin[a].total_cmp(&dmin[b]));
            let Some(best) = best else { break };
            out.push(pool[best].to_vec());
            let zb = z[best];
            taken.push(zb);
            for (d, u) in dmin.iter_mut().zip(&z) {
                *d = d.min(sq(u, &zb).sqrt());
            }
        }
    }
    // Only if a pattern's pool ran out (duplicate candidates): uniform draws.
    while out.len() < count {
        out.push(draw(rng, t_max).to_vec());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp_fit::FitOptions;
    use crate::solver::within_policy;
    use crate::{SolverConfig, Table};
    use paul_twin::generator::{Generator, GeneratorConfig};

    /// A table of `n` samples of the physics.
    fn table(n: u64) -> Table {
        let arm = paul_twin::physics::Arm::new(&paul_common::config::SimParams::default(), 3)
            .expect("arm");
        let samples: Vec<_> = Generator::new(
            arm,
            GeneratorConfig {
                samples: Some(n),
                seed: 5,
                ..GeneratorConfig::default()
            },
        )
        .collect();
        Table::from_samples(None, &samples).expect("table")
    }

    fn solver(n: u64) -> Solver {
        let table = table(n);
        let mut cfg = SolverConfig::new(1000.0);
        cfg.fit = FitOptions {
            iterations: 15,
            ..FitOptions::default()
        };
        let mut s = Solver::new(cfg, table);
        s.fit().expect("fit");
        s
    }

    /// Mean scaled distance of `picks` from the table's nearest sample.
    fn mean_gap(s: &Solver, picks: &[Times]) -> f64 {
        let gp = s.model().expect("model");
        let xs: Vec<Times> = s
            .table()
            .entries()
            .iter()
            .map(|e| gp.scaled(&e.times_ms))
            .collect();
        let index = TimesIndex::from_points(&xs);
        let total: f64 = picks
            .iter()
            .map(|t| index.nearest(&gp.scaled(t), 1)[0].1)
            .sum();
        total / picks.len() as f64
    }

    #[test]
    fn picks_follow_the_rules_even_out_the_patterns_and_fill_holes() {
        let s = solver(150);
        let req = SuggestRequest {
            count: 40,
            t_max_ms: Some(800.0),
        };
        let r = suggest(&s, &req, 3).expect("suggest");
        assert_eq!(r.strategy, STRATEGY);
        assert_eq!(r.times_ms.len(), 40);
        let picks: Vec<Times> = r
            .times_ms
            .iter()
            .map(|t| t.clone().try_into().expect("nine times"))
            .collect();
        for (i, t) in picks.iter().enumerate() {
            assert!(within_policy(t), "{t:?}");
            assert!(t.iter().all(|v| (0.0..800.0).contains(v)), "{t:?}");
            assert!(picks[..i].iter().all(|o| o != t), "a duplicate pick");
        }
        // Water-filling: no pattern holds more than one sample more than any
        // pattern that got no pick.
        let mut have = [0usize; PATTERNS];
        for e in s.table().entries() {
            have[pattern_of(&e.times_ms).expect("the rules")] += 1;
        }
        let mut got = [0usize; PATTERNS];
        for t in &picks {
            got[pattern_of(t).expect("the rules")] += 1;
        }
        let top = (0..PATTERNS)
            .filter(|&p| got[p] > 0)
            .map(|p| have[p] + got[p])
            .max()
            .expect("picks");
        assert!(
            (0..PATTERNS).all(|p| have[p] + got[p] + 1 >= top),
            "table {have:?}, picks {got:?}"
        );
        // Farther from the table than uniform draws.
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let uniform: Vec<Times> = (0..40).map(|_| draw(&mut rng, 800.0)).collect();
        let (a, u) = (mean_gap(&s, &picks), mean_gap(&s, &uniform));
        assert!(a > u, "mean scaled gap: picks {a:.4}, uniform {u:.4}");
    }

    #[test]
    fn large_requests_and_no_model() {
        let s = solver(60);
        let req = SuggestRequest {
            count: 600,
            t_max_ms: None,
        };
        let r = suggest(&s, &req, 1).expect("suggest");
        assert_eq!((r.times_ms.len(), r.strategy.as_str()), (600, STRATEGY));
        // Not fitted yet: unavailable, or with too few samples for a model, uniform.
        let bare = Solver::new(SolverConfig::new(1000.0), s.table().clone());
        let e = suggest(&bare, &req, 1).expect_err("no model yet");
        assert_eq!(e.error, ErrorKind::Unavailable, "{e:?}");
        let few = Solver::new(SolverConfig::new(1000.0), table(5));
        let r = suggest(&few, &req, 1).expect("suggest");
        assert_eq!((r.times_ms.len(), r.strategy.as_str()), (600, "uniform"));
        for t in [0, MAX_COUNT + 1] {
            let bad = SuggestRequest {
                count: t,
                t_max_ms: None,
            };
            assert!(suggest(&s, &bad, 1).is_err());
        }
    }

    #[test]
    fn patterns_and_quotas() {
        let mut t = [0.0; CHANNELS];
        t[1] = 5.0;
        t[2] = 5.0; // segment 1: bladder 0 at zero
        t[3] = 5.0;
        t[5] = 5.0; // segment 2: bladder 1
        t[6] = 5.0;
        t[7] = 5.0; // segment 3: bladder 2
        assert_eq!(pattern_of(&t), Some(5));
        t[0] = 1.0;
        assert_eq!(pattern_of(&t), None);
        let mut have = [3usize; PATTERNS];
        have[4] = 0;
        let q = quotas(&have, 5, &mut ChaCha8Rng::seed_from_u64(1));
        assert!(q[4] >= 3, "{q:?}");
        assert_eq!(q.iter().sum::<usize>(), 5);
        assert!((0..PATTERNS).all(|p| have[p] + q[p] <= 4));
    }
}
