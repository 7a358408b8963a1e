//! Hyper-parameters of the Gaussian process, chosen from the data: the ARD
//! length scales, signal and noise variances, and the valve's rise time
//! (below) that maximise the marginal likelihood of the positions (outputs
//! standardised), found by iRprop− on the analytic gradient. Nothing is tuned
//! by hand to one rig.
//!
//! *The valve's rise.* A valve's flow rises after it opens (valve response,
//! tube), so a bladder inflated for `t` holds the air of `t − τ(1 − e^(−t/τ))`
//! at full flow: almost none for `t` of a few `τ`, then one more per ms. The
//! kernel sees each time through that map ([`warp`]), `τ` learnt with the
//! rest (it tends to 0, no map, on a rig without such a lag). The pose's
//! bend near a short time is then no longer a curve a smooth kernel of the
//! arm's long length scales cannot follow (on the simulated rig it halves the
//! FK error: `examples/figures.rs`).
//!
//! The likelihood is evaluated on a subset of at most `subset` samples (its
//! cost is cubic): a random subset for tables the exact GP can hold, the
//! samples nearest a random one for larger, projected tables (so the length
//! scales fit the data's density). Dense algebra stays in nalgebra (no BLAS threads).

use nalgebra::DMatrix;
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::linalg;
use crate::table::{Times, CHANNELS};

/// The model's outputs: position x, y, z (mm), quaternion w, x, y, z.
pub const OUT: usize = 7;
/// One row's outputs ([`OUT`]).
pub type Out = [f64; OUT];

/// ARD RBF kernel parameters (inputs in units of `t_max`, outputs standardised).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpParams {
    /// Length scale per channel, in units of `t_max`.
    pub length: [f64; CHANNELS],
    /// Signal variance.
    pub signal_var: f64,
    /// Noise variance.
    pub noise_var: f64,
    /// The valve's rise time `τ`, in units of `t_max` ([`warp`]).
    pub rise: f64,
}

/// A time `x` (units of `t_max`) as the kernel sees it: the full-flow time a
/// first-order rise of time constant `rise` leaves of it, `x − τ(1 − e^(−x/τ))`.
pub fn warp(x: f64, rise: f64) -> f64 {
    let r = x / rise;
    if r > 40.0 {
        x - rise
    } else {
        x - rise * (-(-r).exp_m1())
    }
}

/// `d warp / dx`: `1 − e^(−x/τ)` (0 at `x = 0`).
pub fn warp_slope(x: f64, rise: f64) -> f64 {
    let r = x / rise;
    if r > 40.0 {
        1.0
    } else {
        -(-r).exp_m1()
    }
}

/// `d warp / d ln τ`: `x e^(−x/τ) − τ(1 − e^(−x/τ))`.
fn warp_by_log_rise(x: f64, rise: f64) -> f64 {
    let r = x / rise;
    if r > 40.0 {
        -rise
    } else {
        x * (-r).exp() - rise * (-(-r).exp_m1())
    }
}

impl Default for GpParams {
    fn default() -> Self {
        Self {
            length: [0.5; CHANNELS],
            signal_var: 1.0,
            noise_var: 0.01,
            rise: 0.02,
        }
    }
}

/// Largest table fitted as one exact GP, and the rows a larger one is
/// projected on. On the simulated rig 1 500, 2 000 and 3 000 rows give a
/// 9 600-row table's FK error as 0.615, 0.609 and 0.607 mm against the
/// noise-free physics (`examples/figures.rs floor`); the fit's cost grows
/// with the square (100 000 rows on 2 000: 13 s, `services/solver/benches/solver.rs`).
pub const BASIS: usize = 2000;

/// How to search for the hyper-parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// Largest subset the likelihood is evaluated on.
    pub subset: usize,
    /// Optimiser iterations.
    pub iterations: usize,
    /// Seed of the subset draw.
    pub seed: u64,
    /// Largest table fitted as one exact GP; a larger one is projected on
    /// this many of its rows ([`crate::projection`]), and its likelihood's
    /// subset is the samples nearest a random one.
    pub basis: usize,
    /// Largest subset the rise time's leave-one-out error is evaluated on
    /// (0: the likelihood's rise is kept).
    pub loo_subset: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            subset: 400,
            iterations: 50,
            seed: 7,
            basis: BASIS,
            loo_subset: 1000,
        }
    }
}

const P: usize = CHANNELS + 3;

fn to_theta(p: &GpParams) -> [f64; P] {
    let mut t = [0.0; P];
    for d in 0..CHANNELS {
        t[d] = p.length[d].ln();
    }
    t[CHANNELS] = p.signal_var.ln();
    t[CHANNELS + 1] = p.noise_var.ln();
    t[CHANNELS + 2] = p.rise.ln();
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
        rise: t[CHANNELS + 2].exp(),
    }
}

/// Bounds of the log-parameters: length, signal, noise, rise.
const LO: [f64; 4] = [-4.0, -5.0, -13.0, -9.2];
const HI: [f64; 4] = [3.5, 7.0, 1.0, -0.7];

fn clamp_theta(t: &mut [f64; P]) {
    for (d, v) in t.iter_mut().enumerate() {
        let k = if d < CHANNELS { 0 } else { d - CHANNELS + 1 };
        *v = v.clamp(LO[k], HI[k]);
    }
}

/// Negative log marginal likelihood (per sample and output) and its gradient
/// over the log-parameters, for times `raw` (units of `t_max`). `None` if the
/// kernel matrix is not positive definite.
pub fn nlml(raw: &[[f64; CHANNELS]], y: &DMatrix<f64>, p: &GpParams) -> Option<(f64, [f64; P])> {
    let m = raw.len();
    let dout = y.ncols() as f64;
    let inv_l2 = inv_l2(p);
    let x = warped(raw, p.rise);
    let dx: Vec<[f64; CHANNELS]> = raw
        .iter()
        .map(|v| v.map(|t| warp_by_log_rise(t, p.rise)))
        .collect();
    let kf = signal_kernel(&x, p);
    let mut k = kf.clone();
    for i in 0..m {
        k[(i, i)] += p.noise_var;
    }
    let chol = linalg::cholesky(k)?;
    let a = chol.solve(y);
    let logdet: f64 = chol.l_dirty().diagonal().iter().map(|v| 2.0 * v.ln()).sum();
    let fit: f64 = y.iter().zip(a.iter()).map(|(u, v)| u * v).sum();
    let value = 0.5 * fit + 0.5 * dout * logdet;
    let kinv = linalg::inverse(&chol);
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
                let dd = x[i][d] - x[j][d];
                g[d] += wk * dd * dd * inv_l2[d];
                g[CHANNELS + 2] -= wk * dd * (dx[i][d] - dx[j][d]) * inv_l2[d];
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
    if n <= opts.basis {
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
    rise_by_cross_validation(x, y, from_theta(&best.1), opts)
}

/// `p` with its rise time chosen by leave-one-out error on up to
/// `opts.loo_subset` samples (another subset than the likelihood's): a
/// pattern search in `ln τ` from the likelihood's value, then a parabola
/// through the best three. The likelihood of a subset sparser than the
/// table prefers a shorter rise than predictions from the whole table want
/// (on the simulated rig 29 ms against 38; FK error 2.57 mm against 2.33).
fn rise_by_cross_validation(
    x: &[[f64; CHANNELS]],
    y: &DMatrix<f64>,
    p: GpParams,
    opts: &FitOptions,
) -> GpParams {
    if opts.loo_subset < 2 {
        return p;
    }
    let o = FitOptions {
        subset: opts.loo_subset,
        seed: opts.seed.wrapping_add(1),
        ..*opts
    };
    let idx = subset(x, &o);
    let xs: Vec<[f64; CHANNELS]> = idx.iter().map(|&i| x[i]).collect();
    let ys = DMatrix::from_fn(idx.len(), y.ncols(), |r, c| y[(idx[r], c)]);
    let loo = |l: f64| loo_mse(&xs, &ys, &with_log_rise(&p, l)).unwrap_or(f64::INFINITY);
    let step = 1.25f64.ln();
    let l0 = p.rise.ln();
    let mut tried = vec![(l0, loo(l0))];
    let up = (l0 + step, loo(l0 + step));
    tried.push(up);
    let dir = if up.1 < tried[0].1 { 1.0 } else { -1.0 };
    let mut last = if dir > 0.0 { up } else { tried[0] };
    for _ in 0..6 {
        let l = last.0 + dir * step;
        let next = (l, loo(l));
        tried.push(next);
        if next.1 >= last.1 {
            break;
        }
        last = next;
    }
    // A parabola through the best point and its neighbours on the grid.
    tried.sort_by(|a, b| a.0.total_cmp(&b.0));
    let best = (0..tried.len())
        .min_by(|&a, &b| tried[a].1.total_cmp(&tried[b].1))
        .unwrap_or(0);
    if best > 0 && best + 1 < tried.len() {
        let [(a, fa), (b, fb), (c, fc)] = [tried[best - 1], tried[best], tried[best + 1]];
        let den = (b - a) * (fb - fc) - (b - c) * (fb - fa);
        if den.abs() > 0.0 {
            let v = b - 0.5 * ((b - a).powi(2) * (fb - fc) - (b - c).powi(2) * (fb - fa)) / den;
            if v > a && v < c {
                tried.push((v, loo(v)));
            }
        }
    }
    let (l, _) = tried
        .into_iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((l0, 0.0));
    with_log_rise(&p, l)
}

/// `p` with the rise time `e^l` (within its bounds).
fn with_log_rise(p: &GpParams, l: f64) -> GpParams {
    GpParams {
        rise: l.clamp(LO[3], HI[3]).exp(),
        ..*p
    }
}

/// Leave-one-out mean squared error of the GP of `p` on `raw`, `y` (closed
/// form: the residual of sample `i` is `[K⁻¹y]ᵢ / [K⁻¹]ᵢᵢ`).
pub fn loo_mse(raw: &[[f64; CHANNELS]], y: &DMatrix<f64>, p: &GpParams) -> Option<f64> {
    let m = raw.len();
    let mut k = signal_kernel(&warped(raw, p.rise), p);
    for i in 0..m {
        k[(i, i)] += p.noise_var;
    }
    let chol = linalg::cholesky(k)?;
    let a = chol.solve(y);
    // [K⁻¹]ᵢᵢ is the squared norm of column i of L⁻¹ (one triangular solve,
    // not the whole inverse).
    let l_inv = linalg::inverse_factor(&chol);
    let mut sum = 0.0;
    for i in 0..m {
        let kinv_ii = l_inv.column(i).norm_squared();
        for c in 0..y.ncols() {
            sum += (a[(i, c)] / kinv_ii).powi(2);
        }
    }
    Some(sum / (m * y.ncols()) as f64)
}

/// `1 / length²` per channel.
fn inv_l2(p: &GpParams) -> [f64; CHANNELS] {
    p.length.map(|l| 1.0 / (l * l))
}

/// Times `raw` (units of `t_max`) through the rise map ([`warp`]).
fn warped(raw: &[[f64; CHANNELS]], rise: f64) -> Vec<[f64; CHANNELS]> {
    raw.iter().map(|v| v.map(|t| warp(t, rise))).collect()
}

/// The kernel matrix of `x` (warped) without the noise: `σ² e^(−r²/2)`.
fn signal_kernel(x: &[[f64; CHANNELS]], p: &GpParams) -> DMatrix<f64> {
    let inv_len = p.length.map(|l| 1.0 / l);
    let scaled: Vec<Times> = x
        .iter()
        .map(|v| std::array::from_fn(|d| v[d] * inv_len[d]))
        .collect();
    let points: Vec<&Times> = scaled.iter().collect();
    kernel_matrix(p, &points, 0.0)
}

/// The kernel between two scaled inputs (divided by the length scales).
pub fn kernel(p: &GpParams, a: &Times, b: &Times) -> f64 {
    p.signal_var * (-0.5 * sq(a, b)).exp()
}

/// The kernel matrix of `points` (scaled inputs), `diagonal` added on its
/// diagonal (the noise variance, or a jitter): the one builder of every
/// kernel matrix of the model, its fit and its suggestions.
pub fn kernel_matrix(p: &GpParams, points: &[&Times], diagonal: f64) -> DMatrix<f64> {
    let m = points.len();
    let mut k = DMatrix::<f64>::zeros(m, m);
    for a in 0..m {
        k[(a, a)] = p.signal_var + diagonal;
        for b in 0..a {
            let v = kernel(p, points[a], points[b]);
            k[(a, b)] = v;
            k[(b, a)] = v;
        }
    }
    k
}

/// The squared distance of two scaled inputs.
pub fn sq(a: &Times, b: &Times) -> f64 {
    let mut s = 0.0;
    for d in 0..CHANNELS {
        let v = a[d] - b[d];
        s += v * v;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` time vectors (units of `t_max`), about 30 % of the times zero.
    fn random_times(rng: &mut ChaCha8Rng, n: usize) -> Vec<[f64; CHANNELS]> {
        (0..n)
            .map(|_| std::array::from_fn(|_| if rng.gen_bool(0.3) { 0.0 } else { rng.gen() }))
            .collect()
    }

    #[test]
    fn the_valve_rise_map_and_its_derivatives() {
        let rise = 0.05;
        assert_eq!(warp(0.0, rise), 0.0);
        assert_eq!(warp_slope(0.0, rise), 0.0);
        // Long after opening: one full-flow ms per ms, `τ` lost.
        assert!((warp(1.0, rise) - (1.0 - rise)).abs() < 1e-8);
        assert!((warp_slope(1.0, rise) - 1.0).abs() < 1e-8);
        for x in [0.01, 0.05, 0.2, 0.9] {
            let h = 1e-6;
            let fd = (warp(x + h, rise) - warp(x - h, rise)) / (2.0 * h);
            assert!((warp_slope(x, rise) - fd).abs() < 1e-8, "slope at {x}");
            let (lo, hi) = (warp(x, rise * (-h).exp()), warp(x, rise * h.exp()));
            let fd = (hi - lo) / (2.0 * h);
            assert!(
                (warp_by_log_rise(x, rise) - fd).abs() < 1e-8,
                "by ln τ at {x}"
            );
        }
    }

    #[test]
    fn the_fit_finds_the_rise_of_the_data() {
        // Outputs that follow the times through a rise of 0.06 t_max.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let x = random_times(&mut rng, 300);
        let y = DMatrix::from_fn(300, 3, |r, c| {
            let w: Vec<f64> = x[r].iter().map(|&t| warp(t, 0.06)).collect();
            (1.5 * w[c] - w[c + 3]).sin() + 0.5 * w[c + 6] * w[c] + 0.002 * rng.gen::<f64>()
        });
        let p = fit(&x, &y, &FitOptions::default());
        assert!((0.04..0.09).contains(&p.rise), "{p:?}");
        // Without it, no rise to find.
        let y = DMatrix::from_fn(300, 3, |r, c| (1.5 * x[r][c] - x[r][c + 3]).sin());
        let p = fit(&x, &y, &FitOptions::default());
        assert!(p.rise < 0.02, "{p:?}");
    }

    #[test]
    fn the_likelihood_gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let x = random_times(&mut rng, 40);
        let y = DMatrix::from_fn(40, 2, |r, c| {
            (3.0 * warp(x[r][c], 0.05)).sin() + x[r][c + 2] + 0.01 * rng.gen::<f64>()
        });
        let p = GpParams {
            length: std::array::from_fn(|d| 0.4 + 0.05 * d as f64),
            signal_var: 1.3,
            noise_var: 0.02,
            rise: 0.04,
        };
        let (_, g) = nlml(&x, &y, &p).expect("positive definite");
        let theta = to_theta(&p);
        for k in 0..P {
            let h = 1e-5;
            let (mut lo, mut hi) = (theta, theta);
            lo[k] -= h;
            hi[k] += h;
            let f = |t: &[f64; P]| nlml(&x, &y, &from_theta(t)).expect("positive definite").0;
            let fd = (f(&hi) - f(&lo)) / (2.0 * h);
            assert!(
                (g[k] - fd).abs() < 1e-6 * (1.0 + fd.abs()),
                "parameter {k}: {} analytic, {fd} numeric",
                g[k]
            );
        }
    }
}
