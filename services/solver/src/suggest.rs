//! `<ns>/solver/suggest`: the next time vectors worth measuring.
//!
//! The model learns most where a new sample removes the most expected error
//! from the region the user cares about: the whole workspace under the paper's
//! rules, drawn uniformly (what campaigns and held-out evaluations sample).
//! - A *reference set* of uniform draws (below the request's `t_max`) stands
//!   for that region; a *pool* of candidates is drawn the same way.
//! - The `default` model's kernel (the hyper-parameters it learnt, so the
//!   directions the pose is sensitive to count more) gives the exact GP
//!   posterior covariance between candidates and reference points, given every
//!   table sample (live ones too, before any refit). A candidate's score is
//!   how much the variance summed over the reference set would fall if it
//!   were measured (integrated variance reduction, Cohn's "ALC").
//! - The GP's variance is the same wherever the data are equally dense, its
//!   real errors are not: each reference point's variance is weighted by how
//!   the model errs nearby, the mean over its nearest table samples of
//!   (leave-one-out error / leave-one-out standard deviation)². A GP's
//!   leave-one-out residuals are exact and cheap, `r_i = [K⁻¹y]_i / [K⁻¹]_ii`.
//! - Picks are greedy; each one is conditioned on before the next (a rank-one
//!   update of the covariances), which keeps the batch spread out.
//!
//! Measured (`examples/figures.rs adaptive`: 300 uniform samples, then rounds
//! of 150 to 1 200, FK `default` error on 300 uniform held-out samples, three
//! seeds): 0.96× the error of 1 200 uniform samples (the variance-greedy picks
//! this replaces: 1.01×). The `default` model's error falls slowly with data
//! (2 400 uniform samples: 0.86× the error of 1 200), which bounds what any
//! choice of 1 200 samples can gain.
//!
//! Cost: one Cholesky factorisation of the table's kernel matrix (at most
//! [`SuggestOptions::max_rows`] rows: a random subset of larger tables) and a
//! few dense products, about a second for a 1 200-sample table. Beyond
//! [`SuggestOptions::max_picks`] vectors a request's remainder is uniform
//! draws. With no model yet: uniform draws.

use nalgebra::{DMatrix, DVector};
use paul_common::msg::{ErrorReply, SuggestReply, SuggestRequest};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gp::Gp;
use crate::table::{Times, CHANNELS, PER_SEGMENT, SEGMENTS};
use crate::Solver;

/// The label of the adaptive strategy in replies (`uniform` with no model).
pub const STRATEGY: &str = "alc_loo";
/// Most time vectors one request may ask for.
pub const MAX_COUNT: usize = 10_000;
/// Neighbours of the local variance estimate.
const NEIGHBOURS: usize = 24;

/// Knobs of the adaptive strategy (the defaults are what the service uses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SuggestOptions {
    /// Reference points the variance is summed over.
    pub reference: usize,
    /// Candidates drawn per requested vector, within `pool_min..=pool_max`.
    pub pool_per_pick: usize,
    /// Fewest candidates.
    pub pool_min: usize,
    /// Most candidates (but never fewer than the vectors asked for).
    pub pool_max: usize,
    /// Most table rows conditioned on (a random subset beyond).
    pub max_rows: usize,
    /// Most vectors chosen adaptively per request (the rest: uniform).
    pub max_picks: usize,
    /// Weight of the leave-one-out calibration: a reference point's variance
    /// counts `(1 − c) + c · z̄²` times (0: plain integrated variance).
    pub calibration: f64,
    /// Table samples whose leave-one-out errors calibrate a reference point.
    pub calibration_k: usize,
    /// Share of the pool drawn around table samples, chosen in proportion to
    /// their squared leave-one-out z-score (the rest: uniform).
    pub near_share: f64,
    /// Spread of those draws, in length scales.
    pub near_spread: f64,
}

impl Default for SuggestOptions {
    fn default() -> Self {
        Self {
            reference: 1000,
            pool_per_pick: 10,
            pool_min: 1000,
            pool_max: 3000,
            max_rows: 1500,
            max_picks: 1000,
            calibration: 1.0,
            calibration_k: 16,
            near_share: 0.0,
            near_spread: 0.5,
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

/// Predictive variance of the model at `u` (scaled) from its nearest samples.
pub fn local_variance(gp: &Gp, u: &Times) -> f64 {
    let p = gp.params();
    let xs = gp.scaled_inputs();
    let rows = gp.nearest_rows(u, NEIGHBOURS);
    let k = rows.len();
    if k == 0 {
        return p.signal_var;
    }
    let kern = |a: &Times, b: &Times| p.signal_var * (-0.5 * sq(a, b)).exp();
    let km = DMatrix::from_fn(k, k, |a, b| {
        kern(&xs[rows[a]], &xs[rows[b]]) + if a == b { p.noise_var } else { 0.0 }
    });
    let ks = DVector::from_fn(k, |a, _| kern(&xs[rows[a]], u));
    match km.cholesky() {
        Some(c) => (p.signal_var - ks.dot(&c.solve(&ks))).max(0.0),
        None => p.signal_var,
    }
}

fn sq(a: &Times, b: &Times) -> f64 {
    let mut s = 0.0;
    for d in 0..CHANNELS {
        let v = a[d] - b[d];
        s += v * v;
    }
    s
}

/// Answers a suggest request with the default strategy.
pub fn suggest(
    solver: &Solver,
    req: &SuggestRequest,
    seed: u64,
) -> Result<SuggestReply, ErrorReply> {
    suggest_with(solver, req, seed, &SuggestOptions::default())
}

/// Answers a suggest request with the strategy `opts`.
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
    let uniform = |rng: &mut ChaCha8Rng, n: usize| -> Vec<Vec<f64>> {
        (0..n).map(|_| draw(rng, t_max).to_vec()).collect()
    };
    let adaptive = req.count.min(opts.max_picks);
    let picked = solver
        .model()
        .and_then(|gp| Alc::new(solver, gp, t_max, opts, adaptive, &mut rng))
        .map(|alc| alc.pick(adaptive));
    let Some(mut times_ms) = picked else {
        return Ok(SuggestReply {
            times_ms: uniform(&mut rng, req.count),
            strategy: "uniform".into(),
        });
    };
    let rest = req.count - times_ms.len();
    times_ms.extend(uniform(&mut rng, rest));
    Ok(SuggestReply {
        times_ms,
        strategy: STRATEGY.into(),
    })
}

/// The integrated-variance criterion over one pool.
struct Alc {
    /// Candidates (ms).
    pool: Vec<Times>,
    /// Posterior covariance candidates × reference points.
    cov: DMatrix<f64>,
    /// Posterior variance of each candidate.
    var: Vec<f64>,
    /// Weight of each reference point.
    weight: Vec<f64>,
    /// Everything needed for a new pick's covariance column: the scaled
    /// candidates then reference points, `L⁻¹ K(X, Z)`, the picks' rank-one
    /// factors so far.
    z: Vec<Times>,
    v: DMatrix<f64>,
    factors: Vec<DVector<f64>>,
    signal_var: f64,
    noise_var: f64,
}

impl Alc {
    fn new(
        solver: &Solver,
        gp: &Gp,
        t_max: f64,
        opts: &SuggestOptions,
        count: usize,
        rng: &mut ChaCha8Rng,
    ) -> Option<Alc> {
        let entries = solver.table().entries();
        let p = *gp.params();
        let (sf, sn) = (p.signal_var, p.noise_var);
        let kern = |a: &Times, b: &Times| sf * (-0.5 * sq(a, b)).exp();
        // The conditioning rows: every table sample (or a random subset).
        let rows: Vec<usize> = if entries.len() > opts.max_rows {
            let mut r = sample(rng, entries.len(), opts.max_rows).into_vec();
            r.sort_unstable();
            r
        } else {
            (0..entries.len()).collect()
        };
        let n = rows.len();
        if n < 2 {
            return None;
        }
        let x: Vec<Times> = rows
            .iter()
            .map(|&r| gp.scaled(&entries[r].times_ms))
            .collect();
        let mut k = DMatrix::<f64>::zeros(n, n);
        for a in 0..n {
            k[(a, a)] = sf + sn;
            for b in 0..a {
                let v = kern(&x[a], &x[b]);
                k[(a, b)] = v;
                k[(b, a)] = v;
            }
        }
        let chol = k.cholesky()?;
        let mut linv = DMatrix::<f64>::identity(n, n);
        if !chol.l_dirty().solve_lower_triangular_mut(&mut linv) {
            return None;
        }
        // Leave-one-out z² of every row, positions only, mm-weighted.
        let (mean, sd) = gp.output_scale();
        let y = DMatrix::from_fn(n, 3, |i, c| {
            (entries[rows[i]].position_mm[c] - mean[c]) / sd[c]
        });
        let alpha = chol.solve(&y);
        let w2: Vec<f64> = (0..3).map(|c| sd[c] * sd[c]).collect();
        let w2sum: f64 = w2.iter().sum();
        let z2: Vec<f64> = (0..n)
            .map(|i| {
                let d: f64 = linv.column(i).norm_squared(); // [K⁻¹]_ii
                let e: f64 = (0..3).map(|c| w2[c] * alpha[(i, c)].powi(2)).sum();
                e / (d * w2sum)
            })
            .collect();
        // Reference set and its weights.
        let reference: Vec<Times> = (0..opts.reference)
            .map(|_| gp.scaled(&draw(rng, t_max)))
            .collect();
        let ck = opts.calibration_k.clamp(1, n);
        let weight: Vec<f64> = reference
            .iter()
            .map(|r| {
                let mut d: Vec<(f64, usize)> =
                    x.iter().enumerate().map(|(i, xi)| (sq(xi, r), i)).collect();
                d.select_nth_unstable_by(ck - 1, |a, b| a.0.total_cmp(&b.0));
                let zbar = d[..ck].iter().map(|v| z2[v.1]).sum::<f64>() / ck as f64;
                (1.0 - opts.calibration) + opts.calibration * zbar
            })
            .collect();
        // The pool: uniform draws, and some around the samples the model errs on.
        let np = (count * opts.pool_per_pick)
            .max(opts.pool_min)
            .min(opts.pool_max)
            .max(count);
        let near = ((np as f64) * opts.near_share.clamp(0.0, 1.0)) as usize;
        let total_z2: f64 = z2.iter().sum();
        let t_hi = t_max * (1.0 - f64::EPSILON);
        let mut pool: Vec<Times> = Vec::with_capacity(np);
        for _ in 0..near {
            let mut pick = rng.gen::<f64>() * total_z2;
            let mut i = 0;
            while i + 1 < n && pick > z2[i] {
                pick -= z2[i];
                i += 1;
            }
            let base = entries[rows[i]].times_ms;
            let mut t = [0.0; CHANNELS];
            for d in 0..CHANNELS {
                if base[d] > 0.0 {
                    let sd = opts.near_spread * p.length[d] * solver.table().t_max_ms();
                    t[d] = (base[d] + sd * gaussian(rng)).clamp(0.0, t_hi);
                }
            }
            pool.push(t);
        }
        while pool.len() < np {
            pool.push(draw(rng, t_max));
        }
        let nc = pool.len();
        let mut z: Vec<Times> = pool.iter().map(|t| gp.scaled(t)).collect();
        z.extend(reference.iter().copied());
        let m = z.len();
        let kxz = DMatrix::from_fn(n, m, |i, j| kern(&x[i], &z[j]));
        let v = &linv * &kxz;
        drop((linv, kxz));
        let var: Vec<f64> = (0..nc)
            .map(|c| (sf - v.column(c).norm_squared()).max(0.0))
            .collect();
        let nr = reference.len();
        let mut cov = DMatrix::from_fn(nc, nr, |c, r| kern(&z[c], &z[nc + r]));
        let vct = v.columns(0, nc).transpose();
        cov.gemm(-1.0, &vct, &v.columns(nc, nr), 1.0);
        Some(Alc {
            pool,
            cov,
            var,
            weight,
            z,
            v,
            factors: Vec::new(),
            signal_var: sf,
            noise_var: sn,
        })
    }

    /// Greedy picks, each conditioned on before the next.
    fn pick(mut self, count: usize) -> Vec<Vec<f64>> {
        let nc = self.pool.len();
        let nr = self.weight.len();
        let mut taken = vec![false; nc];
        let mut out = Vec::with_capacity(count);
        let mut score = vec![0.0; nc];
        for _ in 0..count.min(nc) {
            score.iter_mut().for_each(|s| *s = 0.0);
            for r in 0..nr {
                let w = self.weight[r];
                for (s, c) in score.iter_mut().zip(self.cov.column(r).iter()) {
                    *s += w * c * c;
                }
            }
            let best = (0..nc)
                .filter(|&c| !taken[c])
                .map(|c| (c, score[c] / (self.var[c] + self.noise_var)))
                .filter(|s| s.1.is_finite())
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((best, _)) = best else { break };
            taken[best] = true;
            out.push(self.pool[best].to_vec());
            // Posterior covariance of every point of Z with the pick.
            let zb = self.z[best];
            let sf = self.signal_var;
            let mut col =
                DVector::from_fn(self.z.len(), |j, _| sf * (-0.5 * sq(&self.z[j], &zb)).exp());
            col.gemv_tr(-1.0, &self.v, &self.v.column(best), 1.0);
            for f in &self.factors {
                col.axpy(-f[best], f, 1.0);
            }
            let f = col / (self.var[best] + self.noise_var).sqrt();
            let (fc, fr) = (f.rows(0, nc), f.rows(nc, nr));
            self.cov.ger(-1.0, &fc, &fr, 1.0);
            for (v, x) in self.var.iter_mut().zip(fc.iter()) {
                *v = (*v - x * x).max(0.0);
            }
            self.factors.push(f);
        }
        out
    }
}

/// A standard normal draw (Box–Muller).
fn gaussian(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>(); // (0, 1]
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp_fit::FitOptions;
    use crate::solver::within_policy;
    use crate::{SolverConfig, Table};
    use paul_sim::generator::{Generator, GeneratorConfig};

    fn solver(n: u64) -> Solver {
        let arm = paul_sim::physics::Arm::new(&paul_common::config::SimParams::default(), 3)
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
        let table = Table::from_samples(None, &samples).expect("table");
        let mut cfg = SolverConfig::new(1000.0);
        cfg.fit = FitOptions {
            iterations: 15,
            ..FitOptions::default()
        };
        let mut s = Solver::new(cfg, table);
        s.fit().expect("fit");
        s
    }

    /// Mean posterior variance over `reference` given the table and `extra`.
    fn integrated_variance(s: &Solver, extra: &[Times], reference: &[Times]) -> f64 {
        let gp = s.model().expect("model");
        let p = gp.params();
        let mut x: Vec<Times> = s.table().entries().iter().map(|e| e.times_ms).collect();
        x.extend_from_slice(extra);
        let x: Vec<Times> = x.iter().map(|t| gp.scaled(t)).collect();
        let kern = |a: &Times, b: &Times| p.signal_var * (-0.5 * sq(a, b)).exp();
        let n = x.len();
        let k = DMatrix::from_fn(n, n, |a, b| {
            kern(&x[a], &x[b]) + if a == b { p.noise_var } else { 0.0 }
        });
        let chol = k.cholesky().expect("positive definite");
        let total: f64 = reference
            .iter()
            .map(|t| {
                let u = gp.scaled(t);
                let ks = DVector::from_fn(n, |a, _| kern(&x[a], &u));
                p.signal_var - ks.dot(&chol.solve(&ks))
            })
            .sum();
        total / reference.len() as f64
    }

    #[test]
    fn picks_follow_the_rules_and_beat_uniform_picks_on_integrated_variance() {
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
        let mut rng = ChaCha8Rng::seed_from_u64(99);
        let reference: Vec<Times> = (0..400).map(|_| draw(&mut rng, 800.0)).collect();
        let uniform: Vec<Times> = (0..40).map(|_| draw(&mut rng, 800.0)).collect();
        let before = integrated_variance(&s, &[], &reference);
        let adaptive = integrated_variance(&s, &picks, &reference);
        let random = integrated_variance(&s, &uniform, &reference);
        assert!(
            adaptive < random && random < before,
            "integrated variance: before {before:.4}, uniform picks {random:.4}, adaptive {adaptive:.4}"
        );
    }

    #[test]
    fn large_requests_fill_up_with_uniform_draws_and_no_model_means_uniform() {
        let s = solver(60);
        let opts = SuggestOptions {
            max_picks: 5,
            ..SuggestOptions::default()
        };
        let req = SuggestRequest {
            count: 12,
            t_max_ms: None,
        };
        let r = suggest_with(&s, &req, 1, &opts).expect("suggest");
        assert_eq!((r.times_ms.len(), r.strategy.as_str()), (12, STRATEGY));
        let bare = Solver::new(SolverConfig::new(1000.0), s.table().clone());
        let r = suggest(&bare, &req, 1).expect("suggest");
        assert_eq!((r.times_ms.len(), r.strategy.as_str()), (12, "uniform"));
        for t in [0, MAX_COUNT + 1] {
            let bad = SuggestRequest {
                count: t,
                t_max_ms: None,
            };
            assert!(suggest(&s, &bad, 1).is_err());
        }
    }
}
