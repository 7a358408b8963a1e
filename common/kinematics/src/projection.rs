//! The Gaussian process of a table too large to factorise whole: weights on
//! the kernels of a basis of its rows, fitted to *every* row (the subset of
//! regressors). Its queries cost what the exact GP of the basis costs, yet
//! the noise of every row averages out: on the simulated rig, 9 600 rows
//! projected on 2 000 err 0.61 mm against the noise-free physics where the
//! exact GP of 2 400 errs 1.23 and a local GP of 256 neighbours 1.20
//! (`examples/figures.rs floor`).
//!
//! With `K_bb = L Lᵀ` and `V = L⁻¹ K_bn`, the weights are
//! `L⁻ᵀ (σ²I + V Vᵀ)⁻¹ V Y`: the same as `(σ²K_bb + K_bn K_nb)⁻¹ K_bn Y`,
//! but the matrix factorised has eigenvalues of at least `σ²`, where the
//! textbook form squares the kernel's condition number and loses the fit
//! (1.4 mm against 0.24 on noise-free data). With the basis every row it is
//! the exact GP.

use nalgebra::DMatrix;

use crate::gp_fit::{kernel, kernel_matrix};
use crate::gp_fit::{GpParams, Out, OUT};
use crate::linalg::{add_lower_gram, cholesky, forward_solve};
use crate::table::Times;

/// Jitter on the basis's kernel matrix, relative to the signal variance.
const JITTER: f64 = 1e-8;
/// Rows whose kernels are formed at once.
const CHUNK: usize = 1024;

/// Weights on the kernels of the rows `basis` of `u` (scaled inputs) that fit
/// the outputs `y` of every row; `None` if a factorisation fails.
pub fn weights(u: &[Times], y: &[Out], basis: &[usize], p: &GpParams) -> Option<Vec<Out>> {
    let m = basis.len();
    let points: Vec<&Times> = basis.iter().map(|&r| &u[r]).collect();
    let kbb = kernel_matrix(p, &points, JITTER * p.signal_var);
    let l = cholesky(kbb)?.l();
    // σ²I + V Vᵀ (its lower triangle) and V Y, over the rows in two halves
    // on two threads.
    let part = |lo: usize, hi: usize| {
        let mut a = DMatrix::<f64>::zeros(m, m);
        let mut b = DMatrix::<f64>::zeros(m, OUT);
        for r0 in (lo..hi).step_by(CHUNK) {
            let r1 = (r0 + CHUNK).min(hi);
            let mut v = DMatrix::from_fn(m, r1 - r0, |r, c| kernel(p, &u[basis[r]], &u[r0 + c]));
            forward_solve(&l, v.as_view_mut());
            let yc = DMatrix::from_fn(r1 - r0, OUT, |r, c| y[r0 + r][c]);
            add_lower_gram(&mut a, &v);
            b.gemm(1.0, &v, &yc, 1.0);
        }
        (a, b)
    };
    let (n, mid) = (u.len(), u.len() / 2);
    let ((mut a, mut b), (a2, b2)) = std::thread::scope(|s| {
        let other = s.spawn(|| part(mid, n));
        (part(0, mid), other.join().expect("the projection's worker"))
    });
    a += a2;
    b += b2;
    for i in 0..m {
        a[(i, i)] += p.noise_var;
    }
    let beta = cholesky(a)?.solve(&b);
    let w = l.transpose().solve_upper_triangular(&beta)?;
    Some((0..m).map(|r| std::array::from_fn(|c| w[(r, c)])).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gp::Gp;
    use crate::gp_fit::FitOptions;
    use crate::gp_fit::{kernel, kernel_matrix};
    use crate::table::{Table, CHANNELS};
    use paul_common::config::SimParams;
    use paul_twin::generator::{Generator, GeneratorConfig};
    use paul_twin::physics::Arm;

    fn predict(u: &[Times], w: &[Out], p: &GpParams, at: &Times) -> Out {
        let mut o = [0.0; OUT];
        for (ui, wi) in u.iter().zip(w) {
            let k = kernel(p, ui, at);
            for c in 0..OUT {
                o[c] += k * wi[c];
            }
        }
        o
    }

    #[test]
    fn with_every_row_in_the_basis_it_is_the_exact_gp() {
        let p = GpParams {
            length: [1.0; CHANNELS],
            signal_var: 4.0,
            noise_var: 1e-3,
            rise: 0.0,
        };
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3);
        let mut draw = || std::array::from_fn(|_| rand::Rng::gen_range(&mut rng, 0.0..1.5));
        let u: Vec<Times> = (0..300).map(|_| draw()).collect();
        let y: Vec<Out> = u
            .iter()
            .enumerate()
            .map(|(i, x)| {
                std::array::from_fn(|c| (x[c] + x[c + 2]).sin() + 0.03 * ((i * 7 + c) % 5) as f64)
            })
            .collect();
        let all: Vec<usize> = (0..u.len()).collect();
        let w = weights(&u, &y, &all, &p).unwrap();
        let k = kernel_matrix(&p, &u.iter().take(300).collect::<Vec<_>>(), p.noise_var);
        let ym = DMatrix::from_fn(300, OUT, |r, c| y[r][c]);
        let exact = k.cholesky().unwrap().solve(&ym);
        let exact: Vec<Out> = (0..300)
            .map(|r| std::array::from_fn(|c| exact[(r, c)]))
            .collect();
        for _ in 0..20 {
            let at = draw();
            let (a, b) = (predict(&u, &w, &p, &at), predict(&u, &exact, &p, &at));
            for c in 0..OUT {
                assert!((a[c] - b[c]).abs() < 1e-5, "{a:?} against {b:?}");
            }
        }
    }

    #[test]
    fn the_rows_beyond_the_basis_still_make_the_model_better() {
        let gen = |n: usize, seed: u64, params: &SimParams, noise_mm: f64| {
            let arm = Arm::new(params, 3).unwrap();
            let cfg = GeneratorConfig {
                samples: Some(n as u64),
                seed,
                noise_mm,
                ..GeneratorConfig::default()
            };
            Generator::new(arm, cfg).collect::<Vec<_>>()
        };
        let train = gen(1200, 5, &SimParams::default(), 0.3);
        let clean = SimParams {
            flow_noise: 0.0,
            ..SimParams::default()
        };
        let truth = gen(100, 6, &clean, 0.0);
        let opts = FitOptions {
            basis: 200,
            ..FitOptions::default()
        };
        let error = |gp: &Gp| {
            truth
                .iter()
                .map(|s| {
                    let t = std::array::from_fn(|d| s.times_pct[d] * 10.0);
                    paul_common::geometry::distance_mm(gp.pose(&t).position_mm, s.position_mm)
                })
                .sum::<f64>()
                / truth.len() as f64
        };
        let projected = Gp::fit(&Table::from_samples(None, &train).unwrap(), &opts).unwrap();
        assert!(projected.is_projected());
        let exact = Gp::fit(&Table::from_samples(None, &train[..200]).unwrap(), &opts).unwrap();
        assert!(!exact.is_projected());
        let (ep, ee) = (error(&projected), error(&exact));
        eprintln!("1 200 rows on 200: {ep:.2} mm; the exact GP of 200: {ee:.2} mm");
        assert!(ep < 0.8 * ee, "{ep:.2} mm against {ee:.2}");
    }
}
