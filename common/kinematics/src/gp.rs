//! The `default` forward model: a Gaussian process (ARD RBF kernel) from the
//! nine times, each seen through the valves' learnt rise
//! ([`gp_fit::warp`]), to the pose (position and the quaternion's four
//! components, standardised), with hyper-parameters from the marginal
//! likelihood and leave-one-out error ([`crate::gp_fit`]).
//!
//! Up to [`FitOptions::basis`] samples it is the exact GP (one Cholesky
//! factorisation at fit time). A larger table is projected on that many of
//! its rows, drawn at random, with every row in the fit
//! ([`crate::projection`]), so fit time and memory stay linear in the rows.
//! Either way a query is a kernel-weighted sum over at most
//! [`BASIS`] rows, four at a time, with AVX2 where the CPU has it.
//! Gradients with respect to the times are analytic (the inverse solver's
//! least squares uses them).

use nalgebra::{DMatrix, DVector, UnitQuaternion};
use paul_common::geometry::{euler_zyx_deg, quat_wxyz};
use paul_common::msg::{ModelInfo, Pose};
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::gp_fit::{self, kernel_matrix, sq, FitOptions, GpParams};
use crate::table::TimesIndex;
use crate::table::{Table, Times, CHANNELS};
use crate::{projection, SolverError};

pub use crate::gp_fit::{Out, BASIS, OUT};
/// Neighbours of [`Gp::local_variance`].
pub const VARIANCE_NEIGHBOURS: usize = 24;
/// Squared scaled distance beyond which a kernel term is dropped (e^-30).
const CUT: f64 = 60.0;

/// Derivatives of every output by every time (per ms).
pub type Jacobian = [[f64; CHANNELS]; OUT];

/// A fitted Gaussian process.
pub struct Gp {
    params: GpParams,
    t_scale: f64,
    inv_len: [f64; CHANNELS],
    u: Vec<Times>,
    y: Vec<Out>,
    y_mean: Out,
    y_std: Out,
    /// Rows whose kernels the predictions sum: every row, or the
    /// projection's basis.
    basis: usize,
    /// The basis's scaled inputs and weights, [`LANES`] rows a block.
    blocks: Vec<Block>,
    /// Neighbour search over the scaled inputs, for a projected table.
    index: Option<TimesIndex>,
    /// How long [`Gp::fit`] took, s.
    fit_s: f64,
}

/// Rows evaluated together (the loops over a block vectorise).
const LANES: usize = 4;

/// [`LANES`] rows of the exact GP, channel-major: scaled inputs and `K⁻¹Y`.
/// Padding rows have zero weights.
#[derive(Debug, Clone, Copy, Default)]
struct Block {
    u: [[f64; LANES]; CHANNELS],
    a: [[f64; LANES]; OUT],
}

fn blocks(u: &[Times], alpha: &[Out]) -> Vec<Block> {
    u.chunks(LANES)
        .zip(alpha.chunks(LANES))
        .map(|(us, als)| {
            let mut b = Block::default();
            for (j, (ui, ai)) in us.iter().zip(als).enumerate() {
                for d in 0..CHANNELS {
                    b.u[d][j] = ui[d];
                }
                for c in 0..OUT {
                    b.a[c][j] = ai[c];
                }
            }
            b
        })
        .collect()
}

/// Rounds to an integer when added (1.5 · 2^52).
const MAGIC: f64 = 6_755_399_441_055_744.0;
/// ln 2 in two parts (Cody–Waite).
const LN2_HI: f64 = 6.931_471_803_691_238e-1;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// Taylor coefficients of `exp` to degree 12, highest first.
const C: [f64; 13] = [
    1.0 / 479_001_600.0,
    1.0 / 39_916_800.0,
    1.0 / 3_628_800.0,
    1.0 / 362_880.0,
    1.0 / 40_320.0,
    1.0 / 5_040.0,
    1.0 / 720.0,
    1.0 / 120.0,
    1.0 / 24.0,
    1.0 / 6.0,
    0.5,
    1.0,
    1.0,
];

/// The exact GP's sums with AVX2 and FMA, for x86-64 CPUs that have them:
/// the same arithmetic as [`Gp::block_sums`], a block of four rows per
/// 256-bit register.
#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::{Block, Jacobian, Out, C, CHANNELS, CUT, LN2_HI, LN2_LO, MAGIC, OUT};
    use crate::table::Times;

    /// Whether the CPU has AVX2 and FMA (detected once, then cached).
    pub(super) fn available() -> bool {
        is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")
    }

    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn load(v: &[f64; 4]) -> __m256d {
        _mm256_loadu_pd(v.as_ptr())
    }

    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn hsum(v: __m256d) -> f64 {
        let mut out = [0.0; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), v);
        out.iter().sum()
    }

    /// `exp` of each lane, for lanes ≤ 0 (clamped at −700).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn exp(x: __m256d) -> __m256d {
        let x = _mm256_min_pd(
            _mm256_max_pd(x, _mm256_set1_pd(-700.0)),
            _mm256_setzero_pd(),
        );
        let magic = _mm256_set1_pd(MAGIC);
        let t = _mm256_fmadd_pd(x, _mm256_set1_pd(std::f64::consts::LOG2_E), magic);
        let n = _mm256_sub_pd(t, magic);
        let r = _mm256_fnmadd_pd(n, _mm256_set1_pd(LN2_HI), x);
        let r = _mm256_fnmadd_pd(n, _mm256_set1_pd(LN2_LO), r);
        let mut p = _mm256_set1_pd(C[0]);
        for &c in &C[1..] {
            p = _mm256_fmadd_pd(p, r, _mm256_set1_pd(c));
        }
        let n = _mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_castpd_si256(magic));
        let scale = _mm256_slli_epi64::<52>(_mm256_add_epi64(n, _mm256_set1_epi64x(1023)));
        _mm256_mul_pd(p, _mm256_castsi256_pd(scale))
    }

    /// `exp` of four lanes (for the tests).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[cfg(test)]
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn exp4(x: &[f64; 4]) -> [f64; 4] {
        let mut out = [0.0; 4];
        _mm256_storeu_pd(out.as_mut_ptr(), exp(load(x)));
        out
    }

    /// The standardised outputs and, if `JAC`, their derivatives by the
    /// scaled inputs, at `u` (scaled).
    ///
    /// # Safety
    /// The CPU must have AVX2 and FMA.
    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn sums<const JAC: bool>(
        blocks: &[Block],
        u: &Times,
        signal_var: f64,
    ) -> (Out, Option<Jacobian>) {
        let mut q = [_mm256_setzero_pd(); CHANNELS];
        for d in 0..CHANNELS {
            q[d] = _mm256_set1_pd(u[d]);
        }
        let (half, cut, sf) = (
            _mm256_set1_pd(-0.5),
            _mm256_set1_pd(CUT),
            _mm256_set1_pd(signal_var),
        );
        let mut acc = [_mm256_setzero_pd(); OUT];
        let mut ks: Vec<__m256d> = Vec::with_capacity(if JAC { blocks.len() } else { 0 });
        for b in blocks {
            let mut r2 = _mm256_setzero_pd();
            for d in 0..CHANNELS {
                let v = _mm256_sub_pd(load(&b.u[d]), q[d]);
                r2 = _mm256_fmadd_pd(v, v, r2);
            }
            let near = _mm256_cmp_pd::<_CMP_LE_OQ>(r2, cut);
            let k = _mm256_and_pd(_mm256_mul_pd(sf, exp(_mm256_mul_pd(r2, half))), near);
            for c in 0..OUT {
                acc[c] = _mm256_fmadd_pd(k, load(&b.a[c]), acc[c]);
            }
            if JAC {
                ks.push(k);
            }
        }
        let mut out = [0.0; OUT];
        for c in 0..OUT {
            out[c] = hsum(acc[c]);
        }
        if !JAC {
            return (out, None);
        }
        let mut jac = [[0.0; CHANNELS]; OUT];
        for c in 0..OUT {
            let mut m = [_mm256_setzero_pd(); CHANNELS];
            for (b, &k) in blocks.iter().zip(&ks) {
                let w = _mm256_mul_pd(k, load(&b.a[c]));
                for d in 0..CHANNELS {
                    m[d] = _mm256_fmadd_pd(w, load(&b.u[d]), m[d]);
                }
            }
            for d in 0..CHANNELS {
                jac[c][d] = hsum(m[d]) - u[d] * out[c];
            }
        }
        (out, Some(jac))
    }
}

/// `a·b + c` (not fused: without FMA, `mul_add` is a slow library call).
#[inline(always)]
fn fmadd(a: f64, b: f64, c: f64) -> f64 {
    a * b + c
}

/// `exp(x)` of each lane for `x ≤ 0` (clamped at −700): Cody–Waite range
/// reduction and a degree-12 Taylor polynomial, within 2 ulp of `f64::exp`,
/// branch-free so that it vectorises.
#[inline(always)]
fn exp_lanes(x: &[f64; LANES]) -> [f64; LANES] {
    // One operation over all lanes at a time, so that it vectorises.
    let mut t = [0.0; LANES];
    let mut r = [0.0; LANES];
    for j in 0..LANES {
        let xj = x[j].clamp(-700.0, 0.0);
        t[j] = fmadd(xj, std::f64::consts::LOG2_E, MAGIC);
        let n = t[j] - MAGIC;
        r[j] = fmadd(-n, LN2_LO, fmadd(-n, LN2_HI, xj));
    }
    let mut p = [C[0]; LANES];
    for &c in &C[1..] {
        for j in 0..LANES {
            p[j] = fmadd(p[j], r[j], c);
        }
    }
    let mut out = [0.0; LANES];
    for j in 0..LANES {
        let n = (t[j].to_bits() as i64).wrapping_sub(MAGIC.to_bits() as i64);
        out[j] = p[j] * f64::from_bits(((n + 1023) as u64) << 52);
    }
    out
}

impl std::fmt::Debug for Gp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gp")
            .field("samples", &self.u.len())
            .field("params", &self.params)
            .field("basis", &self.basis)
            .finish()
    }
}

impl Gp {
    /// Fits hyper-parameters and the model on every row of `table`.
    pub fn fit(table: &Table, opts: &FitOptions) -> Result<Gp, SolverError> {
        let started = std::time::Instant::now();
        let n = table.len();
        if n < 2 {
            return Err(SolverError::Empty);
        }
        let t_scale = table.t_max_ms();
        let x: Vec<Times> = table
            .entries()
            .iter()
            .map(|e| e.times_ms.map(|t| t / t_scale))
            .collect();
        let raw: Vec<Out> = table
            .entries()
            .iter()
            .map(|e| {
                let (p, q) = (e.position_mm, e.quaternion_wxyz);
                [p[0], p[1], p[2], q[0], q[1], q[2], q[3]]
            })
            .collect();
        let mut y_mean = [0.0; OUT];
        let mut y_std = [0.0; OUT];
        for c in 0..OUT {
            let m = raw.iter().map(|r| r[c]).sum::<f64>() / n as f64;
            let v = raw.iter().map(|r| (r[c] - m).powi(2)).sum::<f64>() / n as f64;
            y_mean[c] = m;
            y_std[c] = v.sqrt().max(1e-9);
        }
        let y: Vec<Out> = raw
            .iter()
            .map(|r| std::array::from_fn(|c| (r[c] - y_mean[c]) / y_std[c]))
            .collect();
        let pos = DMatrix::from_fn(n, 3, |r, c| y[r][c]);
        let params = gp_fit::fit(&x, &pos, opts);
        let inv_len = params.length.map(|l| 1.0 / l);
        let u: Vec<Times> = x
            .iter()
            .map(|v| std::array::from_fn(|d| gp_fit::warp(v[d], params.rise) * inv_len[d]))
            .collect();
        let mut gp = Gp {
            params,
            t_scale,
            inv_len,
            u,
            y,
            y_mean,
            y_std,
            basis: n,
            blocks: Vec::new(),
            index: None,
            fit_s: 0.0,
        };
        let (basis, weights) = if n > opts.basis {
            let mut rng = ChaCha8Rng::seed_from_u64(opts.seed);
            let mut basis = sample(&mut rng, n, opts.basis).into_vec();
            basis.sort_unstable();
            let w = projection::weights(&gp.u, &gp.y, &basis, &gp.params);
            gp.index = Some(TimesIndex::from_points(&gp.u));
            (basis, w)
        } else {
            let all: Vec<usize> = (0..n).collect();
            let w = gp.solve(&all);
            (all, w)
        };
        let weights = weights.ok_or(SolverError::Singular)?;
        let ub: Vec<Times> = basis.iter().map(|&r| gp.u[r]).collect();
        gp.blocks = blocks(&ub, &weights);
        gp.basis = basis.len();
        gp.fit_s = started.elapsed().as_secs_f64();
        Ok(gp)
    }

    /// K⁻¹ Y over the rows `idx`.
    fn solve(&self, idx: &[usize]) -> Option<Vec<Out>> {
        let m = idx.len();
        let points: Vec<&Times> = idx.iter().map(|&i| &self.u[i]).collect();
        let k = kernel_matrix(&self.params, &points, self.params.noise_var);
        let y = DMatrix::from_fn(m, OUT, |r, c| self.y[idx[r]][c]);
        let alpha = crate::linalg::cholesky(k)?.solve(&y);
        Some(
            (0..m)
                .map(|r| std::array::from_fn(|c| alpha[(r, c)]))
                .collect(),
        )
    }

    /// The mean standard deviation of the position outputs, mm (the scale
    /// of the standardised variance).
    pub fn position_std(&self) -> f64 {
        (self.y_std[0] + self.y_std[1] + self.y_std[2]) / 3.0
    }

    /// What the model was fitted on and learnt, for `<ns>/solver/info`.
    pub fn summary(&self) -> ModelInfo {
        ModelInfo {
            samples: self.u.len() as u64,
            basis: self.basis as u64,
            rise_ms: self.params.rise * self.t_scale,
            noise_mm: self.params.noise_var.sqrt() * self.position_std(),
            fit_s: self.fit_s,
        }
    }

    /// The hyper-parameters in use.
    pub fn params(&self) -> &GpParams {
        &self.params
    }

    /// Rows the model was fitted on.
    pub fn len(&self) -> usize {
        self.u.len()
    }

    /// Whether the model has no rows (never, once fitted).
    pub fn is_empty(&self) -> bool {
        self.u.is_empty()
    }

    /// Whether the model is projected on a basis of its rows
    /// ([`crate::projection`]) rather than the exact GP of all.
    pub fn is_projected(&self) -> bool {
        self.basis < self.u.len()
    }

    /// Approximate memory held, bytes.
    pub fn memory_bytes(&self) -> usize {
        let n = self.u.len();
        n * (CHANNELS + OUT) * 8
            + self.blocks.len() * std::mem::size_of::<Block>()
            + self.index.as_ref().map_or(0, |_| n * (6 * 8 + 8 + 8))
    }

    /// The mean and standard deviation of each output (the model works on
    /// standardised outputs).
    pub fn output_scale(&self) -> (&[f64; OUT], &[f64; OUT]) {
        (&self.y_mean, &self.y_std)
    }

    /// `times` (ms) in the length-scaled space (through the valve's rise, [`gp_fit::warp`]).
    pub fn scaled(&self, times: &Times) -> Times {
        std::array::from_fn(|d| {
            gp_fit::warp(times[d] / self.t_scale, self.params.rise) * self.inv_len[d]
        })
    }

    /// `d scaled / d times` (per ms), channel by channel.
    fn scaled_slope(&self, times: &Times) -> Times {
        std::array::from_fn(|d| {
            gp_fit::warp_slope(times[d] / self.t_scale, self.params.rise) * self.inv_len[d]
                / self.t_scale
        })
    }

    /// The model's outputs at `times` (ms), and their Jacobian if asked.
    pub fn eval(&self, times: &Times, want_jac: bool) -> (Out, Option<Jacobian>) {
        let u = self.scaled(times);
        if want_jac {
            self.finish(times, self.sum_blocks::<true>(&u))
        } else {
            self.finish(times, self.sum_blocks::<false>(&u))
        }
    }

    /// The `k` training rows nearest `u` in the scaled space.
    pub fn nearest_rows(&self, u: &Times, k: usize) -> Vec<usize> {
        if let Some(index) = &self.index {
            return index.nearest(u, k).into_iter().map(|(r, _)| r).collect();
        }
        let mut d: Vec<(usize, f64)> = self
            .u
            .iter()
            .enumerate()
            .map(|(i, x)| (i, sq(x, u)))
            .collect();
        let k = k.min(d.len());
        if k == 0 {
            return Vec::new();
        }
        d.select_nth_unstable_by(k - 1, |a, b| a.1.total_cmp(&b.1));
        d[..k].iter().map(|v| v.0).collect()
    }

    /// Predictive variance of the model at `u` (scaled), from its
    /// [`VARIANCE_NEIGHBOURS`] nearest samples: IK's penalty on an answer
    /// where the model extrapolates.
    pub fn local_variance(&self, u: &Times) -> f64 {
        let p = &self.params;
        let rows = self.nearest_rows(u, VARIANCE_NEIGHBOURS);
        let k = rows.len();
        if k == 0 {
            return p.signal_var;
        }
        let points: Vec<&Times> = rows.iter().map(|&r| &self.u[r]).collect();
        let km = kernel_matrix(p, &points, p.noise_var);
        let ks = DVector::from_fn(k, |a, _| gp_fit::kernel(p, &self.u[rows[a]], u));
        match km.cholesky() {
            Some(c) => (p.signal_var - ks.dot(&c.solve(&ks))).max(0.0),
            None => p.signal_var,
        }
    }

    /// The kernel-weighted sums over every block of the basis: the standardised
    /// outputs and, if `JAC`, their derivatives by the scaled inputs. With
    /// AVX2 and FMA when the CPU has them (checked once, at run time).
    fn sum_blocks<const JAC: bool>(&self, u: &Times) -> (Out, Option<Jacobian>) {
        #[cfg(target_arch = "x86_64")]
        if avx2::available() {
            // SAFETY: the CPU has AVX2 and FMA (`available`).
            return unsafe { avx2::sums::<JAC>(&self.blocks, u, self.params.signal_var) };
        }
        self.block_sums::<JAC>(u)
    }

    /// The sums, portably. The Jacobian is a second pass
    /// per output over the kernel values of the first, with its nine
    /// accumulators in registers: `Σ kᵢaᵢ(uᵢ − u) = Σ kᵢaᵢuᵢ − u Σ kᵢaᵢ`.
    #[inline(always)]
    fn block_sums<const JAC: bool>(&self, u: &Times) -> (Out, Option<Jacobian>) {
        let sf = self.params.signal_var;
        let mut acc = [[0.0; LANES]; OUT];
        let mut ks: Vec<[f64; LANES]> = Vec::with_capacity(if JAC { self.blocks.len() } else { 0 });
        for b in &self.blocks {
            let mut r2 = [0.0; LANES];
            for d in 0..CHANNELS {
                for j in 0..LANES {
                    let v = b.u[d][j] - u[d];
                    r2[j] = fmadd(v, v, r2[j]);
                }
            }
            let e = exp_lanes(&r2.map(|v| -0.5 * v));
            let mut k = [0.0; LANES];
            for j in 0..LANES {
                k[j] = if r2[j] > CUT { 0.0 } else { sf * e[j] };
            }
            for c in 0..OUT {
                for j in 0..LANES {
                    acc[c][j] = fmadd(k[j], b.a[c][j], acc[c][j]);
                }
            }
            if JAC {
                ks.push(k);
            }
        }
        let lanes = |v: &[f64; LANES]| v.iter().sum::<f64>();
        let out: Out = std::array::from_fn(|c| lanes(&acc[c]));
        let jac = JAC.then(|| {
            let mut jac = [[0.0; CHANNELS]; OUT];
            for c in 0..OUT {
                let mut m = [[0.0; LANES]; CHANNELS];
                for (b, k) in self.blocks.iter().zip(&ks) {
                    let mut w = [0.0; LANES];
                    for j in 0..LANES {
                        w[j] = k[j] * b.a[c][j];
                    }
                    for d in 0..CHANNELS {
                        for j in 0..LANES {
                            m[d][j] = fmadd(w[j], b.u[d][j], m[d][j]);
                        }
                    }
                }
                for d in 0..CHANNELS {
                    jac[c][d] = lanes(&m[d]) - u[d] * out[c];
                }
            }
            jac
        });
        (out, jac)
    }

    /// Standardised outputs and Jacobian (by scaled inputs) at `times` to
    /// outputs and Jacobian by the times in ms.
    fn finish(
        &self,
        times: &Times,
        (acc, jac): (Out, Option<Jacobian>),
    ) -> (Out, Option<Jacobian>) {
        let out = std::array::from_fn(|c| self.y_mean[c] + self.y_std[c] * acc[c]);
        let jac = jac.map(|jac| {
            let slope = self.scaled_slope(times);
            std::array::from_fn(|c| std::array::from_fn(|d| jac[c][d] * self.y_std[c] * slope[d]))
        });
        (out, jac)
    }

    /// The predicted pose at `times` (ms).
    pub fn pose(&self, times: &Times) -> Pose {
        to_pose(&self.eval(times, false).0)
    }

    /// The predicted pose at `times` (ms) and its derivatives by each time
    /// ([`pose_rates`] of the outputs' Jacobian, which includes the valves'
    /// rise and the length scales).
    pub fn pose_with_rates(&self, times: &Times) -> (Pose, PoseRates) {
        let (o, j) = self.eval(times, true);
        let rates = match j {
            Some(j) => pose_rates(&o, &j),
            None => PoseRates::default(),
        };
        (to_pose(&o), rates)
    }
}

/// The pose's derivatives by each time, channel by channel
/// ([`Gp::pose_with_rates`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PoseRates {
    /// `d position / d t_c`, mm per ms.
    pub position_mm_per_ms: [[f64; 3]; CHANNELS],
    /// The rate of rotation by `t_c` as a rotation vector in the rig frame,
    /// applied on the left (`q(t + h) ≈ exp(ω h) q(t)`), degrees per ms.
    pub rotation_deg_per_ms: [[f64; 3]; CHANNELS],
}

/// The pose's rates from the model's outputs `o` and their Jacobian `j`.
///
/// The outputs hold the position and an unnormalised quaternion
/// `q = (w, v)`, which [`to_pose`] normalises to `q̂ = q / |q|`. A rotation
/// rate `ω` on the left means `dq̂ = ½ (0, ω) ⊗ q̂`, so
/// `(0, ω) = 2 dq̂ ⊗ q̂*`. Differentiating the normalisation,
/// `dq̂ = (dq − q̂ (q̂ · dq)) / |q|`, and the radial part `q̂ ⊗ q̂* = 1` has no
/// vector part, so `ω = 2 vec(dq ⊗ q*) / |q|² = 2 (w dv − dw v + v × dv) / |q|²`
/// (radians per ms, reported in degrees).
pub fn pose_rates(o: &Out, j: &Jacobian) -> PoseRates {
    let (w, v) = (o[3], [o[4], o[5], o[6]]);
    let n2 = (w * w + v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).max(1e-300);
    let mut r = PoseRates::default();
    for d in 0..CHANNELS {
        r.position_mm_per_ms[d] = [j[0][d], j[1][d], j[2][d]];
        let dw = j[3][d];
        let dv = [j[4][d], j[5][d], j[6][d]];
        let cross = [
            v[1] * dv[2] - v[2] * dv[1],
            v[2] * dv[0] - v[0] * dv[2],
            v[0] * dv[1] - v[1] * dv[0],
        ];
        r.rotation_deg_per_ms[d] =
            std::array::from_fn(|i| (2.0 * (w * dv[i] - dw * v[i] + cross[i]) / n2).to_degrees());
    }
    r
}

/// A pose from the model's outputs (the quaternion normalised).
pub fn to_pose(o: &Out) -> Pose {
    let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(o[3], o[4], o[5], o[6]));
    Pose {
        position_mm: [o[0], o[1], o[2]],
        quaternion_wxyz: quat_wxyz(&q),
        euler_zyx_deg: euler_zyx_deg(&q),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_twin::generator::{Generator, GeneratorConfig};

    #[test]
    fn fast_exp_matches_the_library() {
        let mut worst: f64 = 0.0;
        for i in 0..=40_000 {
            let x = -(i as f64) * 1e-3 * 17.5;
            let want = x.exp();
            let mut got = vec![exp_lanes(&[x; LANES])[0]];
            #[cfg(target_arch = "x86_64")]
            if avx2::available() {
                // SAFETY: the CPU has AVX2 and FMA (`available`).
                got.push(unsafe { avx2::exp4(&[x; 4]) }[0]);
            }
            for got in got {
                worst = worst.max(((got - want) / want).abs());
            }
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_lanes(&[0.0; LANES])[0], 1.0);
        assert!(exp_lanes(&[-1e9; LANES])[0] < 1e-300);
    }

    /// Kernel-weighted sum over `(row, weight)` terms, plainly.
    fn plain_sum<'a>(
        gp: &Gp,
        u: &Times,
        terms: impl Iterator<Item = (usize, &'a Out)>,
        want_jac: bool,
    ) -> (Out, Option<Jacobian>) {
        let sf = gp.params.signal_var;
        let mut acc = [0.0; OUT];
        let mut jac = [[0.0; CHANNELS]; OUT];
        for (i, a) in terms {
            let ui = &gp.u[i];
            let r2 = sq(u, ui);
            if r2 > CUT {
                continue;
            }
            let k = sf * (-0.5 * r2).exp();
            for c in 0..OUT {
                acc[c] += k * a[c];
            }
            if want_jac {
                for c in 0..OUT {
                    let ka = k * a[c];
                    for d in 0..CHANNELS {
                        jac[c][d] += ka * (ui[d] - u[d]);
                    }
                }
            }
        }
        (acc, want_jac.then_some(jac))
    }

    #[test]
    fn blocked_sums_match_the_plain_sum() {
        let arm = paul_twin::physics::Arm::new(&paul_common::config::SimParams::default(), 3)
            .expect("arm");
        let samples: Vec<_> = Generator::new(
            arm,
            GeneratorConfig {
                samples: Some(203),
                seed: 3,
                ..GeneratorConfig::default()
            },
        )
        .collect();
        let table = Table::from_samples(None, &samples).expect("table");
        let opts = FitOptions {
            iterations: 10,
            ..FitOptions::default()
        };
        let gp = Gp::fit(&table, &opts).expect("fit");
        let all: Vec<usize> = (0..gp.len()).collect();
        let alpha = gp.solve(&all).expect("weights");
        for s in samples.iter().take(20) {
            let t: Times = std::array::from_fn(|d| s.times_pct[d] * 10.0 + 3.0);
            let u = gp.scaled(&t);
            let (o, j) = gp.eval(&t, true);
            let (o2, j2) = gp.finish(&t, plain_sum(&gp, &u, alpha.iter().enumerate(), true));
            let (j, j2) = (j.expect("jacobian"), j2.expect("jacobian"));
            for c in 0..OUT {
                assert!(
                    (o[c] - o2[c]).abs() < 1e-9 * (1.0 + o2[c].abs()),
                    "{o:?} {o2:?}"
                );
                for d in 0..CHANNELS {
                    assert!((j[c][d] - j2[c][d]).abs() < 1e-9 * (1.0 + j2[c][d].abs()));
                }
            }
            assert_eq!(gp.eval(&t, false).0, o);
            // The Jacobian by the times (through the valve's rise) against
            // central differences of the outputs.
            for d in 0..CHANNELS {
                let (mut lo, mut hi) = (t, t);
                lo[d] -= 1e-3;
                hi[d] += 1e-3;
                let (ol, oh) = (gp.eval(&lo, false).0, gp.eval(&hi, false).0);
                for c in 0..OUT {
                    let fd = (oh[c] - ol[c]) / 2e-3;
                    assert!(
                        (j[c][d] - fd).abs() < 1e-5 * (1.0 + fd.abs()),
                        "output {c} by time {d}: {} analytic, {fd} numeric",
                        j[c][d]
                    );
                }
            }
        }
        assert!(gp.params().rise > 0.0, "{:?}", gp.params());
    }
}
