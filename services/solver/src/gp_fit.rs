//! Hyper-parameters of the Gaussian process, chosen from the data: the ARD
//! length scales, signal and noise variances that maximise the marginal
//! likelihood of the positions (outputs standardised), found by iRprop− on
//! the analytic gradient. Nothing is tuned by hand to one rig.
//!
//! The likelihood is evaluated on a subset of at most `subset` samples (its
//! cost is cubic): a random subset for tables the full GP can hold, the
//! samples nearest a random one for larger tables (so the length scales fit
//! the data's density). Dense algebra stays in nalgebra (no BLAS threads).

use nalgebra::DMatrix;
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::table::CHANNELS;

/// ARD RBF kernel parameters (inputs in units of `t_max`, outputs standardised).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpParams {
    /// Length scale per channel, in units of `t_max`.
    pub length: [f64; CHANNELS],
    /// Signal variance.
    pub signal_var: f64,
    /// Noise variance.
    pub noise_var: f64,
}

impl Default for GpParams {
    fn default() -> Self {
        Self {
            length: [0.5; CHANNELS],
            signal_var: 1.0,
            noise_var: 0.01,
        }
    }
}

/// How to search for the hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Largest subset the likelihood is evaluated on.
    pub subset: usize,
    /// Optimiser iterations.
    pub iterations: usize,
    /// Seed of the subset draw.
    pub seed: u64,
    /// Whether to take a local subset (nearest a random sample).
    pub local: bool,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            subset: 400,
            iterations: 50,
            seed: 7,
            local: false,
        }
    }
}

const P: usize = CHANNELS + 2;

fn to_theta(p: &GpParams) -> [f64; P] {
    let mut t = [0.0; P];
    for d in 0..CHANNELS {
        t[d] = p.length[d].ln();
    }
    t[CHANNELS] = p.signal_var.ln();
    t[CHANNELS + 1] = p.noise_var.ln();
    t
}

fn from_theta(t: &[f64; P]) -> GpParams {
    let mut length = [0.0; CHANNELS];
    for d in 0..CHANNELS {
        length[d] = t[d].exp();
    }
    GpParams {
        length,
        signal_var: t[CHANNELS].exp(),
        noise_var: t[CHANNELS + 1].exp(),
    }
}

/// Bounds of the log-parameters.
const LO: [f64; 3] = [-4.0, -5.0, -13.0];
const HI: [f64; 3] = [3.5, 7.0, 1.0];

fn clamp_theta(t: &mut [f64; P]) {
    for (d, v) in t.iter_mut().enumerate() {
        let k = if d < CHANNELS { 0 } else { d - CHANNELS + 1 };
        *v = v.clamp(LO[k], HI[k]);
    }
}

/// Negative log marginal likelihood (per sample and output) and its gradient
/// over the log-parameters. `None` if the kernel matrix is not positive definite.
pub fn nlml(x: &[[f64; CHANNELS]], y: &DMatrix<f64>, p: &GpParams) -> Option<(f64, [f64; P])> {
    let m = x.len();
    let dout = y.ncols() as f64;
    let inv_l2: Vec<f64> = p.length.iter().map(|l| 1.0 / (l * l)).collect();
    let mut kf = DMatrix::<f64>::zeros(m, m);
    for i in 0..m {
        kf[(i, i)] = p.signal_var;
        for j in 0..i {
            let r2: f64 = (0..CHANNELS)
                .map(|d| (x[i][d] - x[j][d]).powi(2) * inv_l2[d])
                .sum();
            let v = p.signal_var * (-0.5 * r2).exp();
            kf[(i, j)] = v;
            kf[(j, i)] = v;
        }
    }
    let mut k = kf.clone();
    for i in 0..m {
        k[(i, i)] += p.noise_var;
    }
    let chol = k.cholesky()?;
    let a = chol.solve(y);
    let logdet: f64 = chol.l().diagonal().iter().map(|v| 2.0 * v.ln()).sum();
    let fit: f64 = y.iter().zip(a.iter()).map(|(u, v)| u * v).sum();
    let value = 0.5 * fit + 0.5 * dout * logdet;
    let kinv = chol.inverse();
    // W = D K^-1 - A A^T; dnlml/dθ = 0.5 Σ W ⊙ dK/dθ
    let mut w = kinv * dout;
    w -= &a * a.transpose();
    let mut g = [0.0; P];
    for i in 0..m {
        g[CHANNELS] += 0.5 * w[(i, i)] * kf[(i, i)];
        g[CHANNELS + 1] += 0.5 * w[(i, i)] * p.noise_var;
        for j in 0..i {
            let wk = w[(i, j)] * kf[(i, j)]; // symmetric: pair counted twice below
            g[CHANNELS] += wk;
            for d in 0..CHANNELS {
                g[d] += wk * (x[i][d] - x[j][d]).powi(2) * inv_l2[d];
            }
        }
    }
    let scale = 1.0 / (m as f64 * dout);
    let g = g.map(|v| v * scale);
    Some((value * scale, g))
}

/// Picks the subset the likelihood is evaluated on.
pub fn subset(x: &[[f64; CHANNELS]], opts: &FitOptions) -> Vec<usize> {
    let n = x.len();
    if n <= opts.subset {
        return (0..n).collect();
    }
    let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
    if !opts.local {
        let mut idx = sample(&mut rng, n, opts.subset).into_vec();
        idx.sort_unstable();
        return idx;
    }
    let c = x[rng.gen_range(0..n)];
    let mut d: Vec<(usize, f64)> = x
        .iter()
        .enumerate()
        .map(|(i, v)| (i, v.iter().zip(&c).map(|(a, b)| (a - b).powi(2)).sum()))
        .collect();
    d.select_nth_unstable_by(opts.subset - 1, |a, b| a.1.total_cmp(&b.1));
    let mut idx: Vec<usize> = d[..opts.subset].iter().map(|v| v.0).collect();
    idx.sort_unstable();
    idx
}

/// Maximises the marginal likelihood of `y` (standardised, one column per
/// output) over inputs `x` (units of `t_max`) from the default start.
pub fn fit(x: &[[f64; CHANNELS]], y: &DMatrix<f64>, opts: &FitOptions) -> GpParams {
    let idx = subset(x, opts);
    let xs: Vec<[f64; CHANNELS]> = idx.iter().map(|&i| x[i]).collect();
    let ys = DMatrix::from_fn(idx.len(), y.ncols(), |r, c| y[(idx[r], c)]);
    let mut theta = to_theta(&GpParams::default());
    let mut step = [0.3f64; P];
    let mut prev_g = [0.0; P];
    let mut best = (f64::INFINITY, theta);
    for _ in 0..opts.iterations {
        let Some((value, g)) = nlml(&xs, &ys, &from_theta(&theta)) else {
            // not positive definite: more noise
            theta[CHANNELS + 1] += 1.0;
            clamp_theta(&mut theta);
            continue;
        };
        if value < best.0 {
            best = (value, theta);
        }
        for d in 0..P {
            let s = g[d] * prev_g[d];
            let mut gd = g[d];
            if s > 0.0 {
                step[d] = (step[d] * 1.2).min(1.0);
            } else if s < 0.0 {
                step[d] = (step[d] * 0.5).max(1e-4);
                gd = 0.0;
            }
            theta[d] -= gd.signum() * step[d] * f64::from(u8::from(gd != 0.0));
            prev_g[d] = gd;
        }
        clamp_theta(&mut theta);
    }
    from_theta(&best.1)
}
