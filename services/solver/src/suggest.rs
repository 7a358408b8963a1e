//! `<ns>/solver/suggest`: the next time vectors worth measuring.
//!
//! Candidates are drawn under the paper's rules (two bladders of each segment,
//! times uniform below `t_max`); each is scored by the `default` model's
//! predictive variance there (a local GP on the nearest table samples, in the
//! length-scaled space the model learnt, so directions the pose is sensitive
//! to count more). Picks are greedy; after each one, candidates near it lose
//! the variance it will explain (times `1 − ρ²`, ρ the kernel correlation),
//! which keeps the picks spread out. With no model yet: uniform draws.

use nalgebra::{DMatrix, DVector};
use paul_common::msg::{ErrorReply, SuggestReply, SuggestRequest};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::gp::Gp;
use crate::table::{Times, CHANNELS, PER_SEGMENT, SEGMENTS};
use crate::Solver;

/// Most time vectors one request may ask for.
pub const MAX_COUNT: usize = 10_000;
/// Candidates drawn per requested vector.
const POOL_PER_PICK: usize = 20;
/// Neighbours of the local variance estimate.
const NEIGHBOURS: usize = 24;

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
    let mut d: Vec<(usize, f64)> = xs.iter().enumerate().map(|(i, x)| (i, sq(x, u))).collect();
    let k = NEIGHBOURS.min(d.len());
    if k == 0 {
        return p.signal_var;
    }
    d.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
    let rows: Vec<usize> = d[..k].iter().map(|v| v.0).collect();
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
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

/// Answers a suggest request.
pub fn suggest(
    solver: &Solver,
    req: &SuggestRequest,
    seed: u64,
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
        let times_ms = (0..req.count)
            .map(|_| draw(&mut rng, t_max).to_vec())
            .collect();
        return Ok(SuggestReply {
            times_ms,
            strategy: "uniform".into(),
        });
    };
    let pool: Vec<Times> = (0..req.count * POOL_PER_PICK)
        .map(|_| draw(&mut rng, t_max))
        .collect();
    let scaled: Vec<Times> = pool.iter().map(|t| gp.scaled(t)).collect();
    let mut score: Vec<f64> = scaled.iter().map(|u| local_variance(gp, u)).collect();
    let mut picked = Vec::with_capacity(req.count);
    for _ in 0..req.count {
        let Some((best, _)) = score
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            break;
        };
        picked.push(pool[best].to_vec());
        score[best] = f64::NEG_INFINITY;
        let ub = scaled[best];
        for (s, u) in score.iter_mut().zip(&scaled) {
            if s.is_finite() {
                let rho = (-0.5 * sq(u, &ub)).exp();
                *s *= 1.0 - rho * rho;
            }
        }
    }
    Ok(SuggestReply {
        times_ms: picked,
        strategy: "gp_variance".into(),
    })
}
