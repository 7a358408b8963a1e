//! The `default` forward model: a Gaussian process (ARD RBF kernel) from the
//! nine times to the pose (position and the quaternion's four components,
//! standardised), with hyper-parameters from the marginal likelihood
//! ([`crate::gp_fit`]).
//!
//! Up to [`FULL_MAX`] samples it is the exact GP (one Cholesky factorisation
//! at fit time, a kernel-weighted sum per query). Beyond that, the same kernel
//! as a local GP on the [`LOCAL_K`] samples nearest the query in the
//! length-scaled time space (a KD-tree), so fit time and memory stay linear
//! and a query costs a small factorisation. Gradients with respect to the
//! times are analytic (the inverse solver's least squares uses them).

use std::num::NonZeroUsize;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use nalgebra::{DMatrix, UnitQuaternion};
use paul_common::geometry::{euler_zyx_deg, quat_wxyz};
use paul_common::msg::Pose;

use crate::gp_fit::{self, FitOptions, GpParams};
use crate::table::{Table, Times, CHANNELS};
use crate::SolverError;

/// Outputs: position x, y, z (mm), quaternion w, x, y, z.
pub const OUT: usize = 7;
/// Largest table fitted as one exact GP.
pub const FULL_MAX: usize = 3000;
/// Neighbours of a local GP query.
pub const LOCAL_K: usize = 64;
/// Squared scaled distance beyond which a kernel term is dropped (e^-30).
const CUT: f64 = 60.0;

type Out = [f64; OUT];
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
    alpha: Option<Vec<Out>>,
    tree: Option<ImmutableKdTree<f64, u64, CHANNELS, 32>>,
}

impl std::fmt::Debug for Gp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gp")
            .field("samples", &self.u.len())
            .field("params", &self.params)
            .field("local", &self.alpha.is_none())
            .finish()
    }
}

impl Gp {
    /// Fits hyper-parameters and the model on every row of `table`.
    pub fn fit(table: &Table, opts: &FitOptions) -> Result<Gp, SolverError> {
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
        let local = n > FULL_MAX;
        let pos = DMatrix::from_fn(n, 3, |r, c| y[r][c]);
        let params = gp_fit::fit(&x, &pos, &FitOptions { local, ..*opts });
        let inv_len = params.length.map(|l| 1.0 / l);
        let u: Vec<Times> = x
            .iter()
            .map(|v| std::array::from_fn(|d| v[d] * inv_len[d]))
            .collect();
        let mut gp = Gp {
            params,
            t_scale,
            inv_len,
            u,
            y,
            y_mean,
            y_std,
            alpha: None,
            tree: None,
        };
        if local {
            gp.tree = Some(ImmutableKdTree::new_from_slice(&gp.u));
        } else {
            let all: Vec<usize> = (0..n).collect();
            gp.alpha = Some(gp.solve(&all).ok_or(SolverError::Singular)?);
        }
        Ok(gp)
    }

    /// K⁻¹ Y over the rows `idx`.
    fn solve(&self, idx: &[usize]) -> Option<Vec<Out>> {
        let m = idx.len();
        let sf = self.params.signal_var;
        let mut k = DMatrix::<f64>::zeros(m, m);
        for a in 0..m {
            k[(a, a)] = sf + self.params.noise_var;
            for b in 0..a {
                let v = sf * (-0.5 * sq(&self.u[idx[a]], &self.u[idx[b]])).exp();
                k[(a, b)] = v;
                k[(b, a)] = v;
            }
        }
        let y = DMatrix::from_fn(m, OUT, |r, c| self.y[idx[r]][c]);
        let alpha = k.cholesky()?.solve(&y);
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

    /// Whether queries use the local GP.
    pub fn is_local(&self) -> bool {
        self.alpha.is_none()
    }

    /// Approximate memory held, bytes.
    pub fn memory_bytes(&self) -> usize {
        let n = self.u.len();
        n * (CHANNELS + 2 * OUT) * 8 + self.tree.as_ref().map_or(0, |_| n * (CHANNELS * 8 + 8))
    }

    /// The training inputs in the length-scaled space the kernel sees.
    pub fn scaled_inputs(&self) -> &[Times] {
        &self.u
    }

    /// `times` (ms) in the length-scaled space.
    pub fn scaled(&self, times: &Times) -> Times {
        std::array::from_fn(|d| times[d] / self.t_scale * self.inv_len[d])
    }

    /// The model's outputs at `times` (ms), and their Jacobian if asked.
    pub fn eval(&self, times: &Times, want_jac: bool) -> (Out, Option<Jacobian>) {
        let u = self.scaled(times);
        match &self.alpha {
            Some(a) => self.sum(&u, a.iter().enumerate(), want_jac),
            None => {
                let idx = self.local_rows(&u);
                let alpha = self
                    .solve(&idx)
                    .unwrap_or_else(|| vec![[0.0; OUT]; idx.len()]);
                self.sum(&u, idx.iter().copied().zip(alpha.iter()), want_jac)
            }
        }
    }

    fn local_rows(&self, u: &Times) -> Vec<usize> {
        let (Some(tree), Some(k)) = (&self.tree, NonZeroUsize::new(LOCAL_K)) else {
            return Vec::new();
        };
        tree.nearest_n::<SquaredEuclidean>(u, k)
            .into_iter()
            .map(|nn| nn.item as usize)
            .collect()
    }

    fn sum<'a>(
        &self,
        u: &Times,
        terms: impl Iterator<Item = (usize, &'a Out)>,
        want_jac: bool,
    ) -> (Out, Option<Jacobian>) {
        let sf = self.params.signal_var;
        let mut acc = [0.0; OUT];
        let mut jac = [[0.0; CHANNELS]; OUT];
        for (i, a) in terms {
            let ui = &self.u[i];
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
        let out = std::array::from_fn(|c| self.y_mean[c] + self.y_std[c] * acc[c]);
        let jac = want_jac.then(|| {
            std::array::from_fn(|c| {
                std::array::from_fn(|d| jac[c][d] * self.y_std[c] * self.inv_len[d] / self.t_scale)
            })
        });
        (out, jac)
    }

    /// The predicted pose at `times` (ms).
    pub fn pose(&self, times: &Times) -> Pose {
        to_pose(&self.eval(times, false).0)
    }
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

fn sq(a: &Times, b: &Times) -> f64 {
    let mut s = 0.0;
    for d in 0..CHANNELS {
        let v = a[d] - b[d];
        s += v * v;
    }
    s
}
