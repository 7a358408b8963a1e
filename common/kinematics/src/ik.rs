//! The `default` inverse solver: redundancy-aware, always inside the rig policy.
//!
//! The arm has more bladders than the pose has degrees of freedom, so very
//! different time vectors reach the same pose; averaging neighbours from
//! different solutions (what the paper does) lands between them, somewhere
//! else. Here:
//! 1. the samples nearest the target pose are the candidates;
//! 2. starts are picked among them one *branch* at a time: a branch is the
//!    candidates close to the start in time space with the same bladder left
//!    at zero in every segment; the start is their inverse-distance mean, so
//!    times from different solutions are never blended;
//! 3. each start is refined by bounded Levenberg–Marquardt on the forward
//!    model (the GP, analytic Jacobian), with that zero bladder of each
//!    segment held at zero (at most two inflated per segment) and every time
//!    inside `0..=t_max`;
//! 4. each solution is scored by its predicted error plus the model's
//!    predictive standard deviation there; of those within
//!    `prefer_within_mm` of the best score, the one nearest
//!    `current_times_ms` wins (or the best if no current state is given).
//!
//! Orientation targets add the quaternion difference to the residual,
//! converted to degrees and weighed by `mm_per_deg` (1° counts as that many mm).

use nalgebra::{SMatrix, SVector, UnitQuaternion};
use paul_common::geometry::{angle_between_deg, quat_from_wxyz};
use paul_common::msg::{Pose, Vec3};

use crate::gp::{to_pose, Gp, OUT};
use crate::table::{Table, Times, CHANNELS, PER_SEGMENT, SEGMENTS};

/// Free variables: two bladders per segment.
const FREE: usize = 2 * SEGMENTS;

/// Knobs of the inverse solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkOptions {
    /// Nearest samples (in position) considered as candidates.
    pub candidates: usize,
    /// Branches refined.
    pub starts: usize,
    /// Levenberg–Marquardt iterations per start.
    pub iterations: usize,
    /// Weight of the model's predictive standard deviation in the choice
    /// between solutions (mm per mm).
    pub uncertainty_weight: f64,
    /// Solutions within this of the best count as equally good, mm.
    pub prefer_within_mm: f64,
    /// A predicted position error above this is unreachable, mm.
    pub reach_tolerance_mm: f64,
    /// A predicted orientation error above this is unreachable, degrees.
    pub reach_tolerance_deg: f64,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            candidates: 32,
            starts: 6,
            iterations: 25,
            uncertainty_weight: 1.0,
            prefer_within_mm: 1.0,
            reach_tolerance_mm: 3.0,
            reach_tolerance_deg: 3.0,
        }
    }
}

/// What to reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkTarget {
    pub position_mm: Vec3,
    pub orientation: Option<UnitQuaternion<f64>>,
    /// Millimetres one degree of orientation error counts as.
    pub mm_per_deg: f64,
}

/// A solution.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    pub times_ms: Times,
    pub predicted: Pose,
    pub error_mm: f64,
    pub error_deg: Option<f64>,
    pub reachable: bool,
}

/// Which bladder of each segment stays at zero: the smallest time.
pub fn zero_pattern(t: &Times) -> [usize; SEGMENTS] {
    std::array::from_fn(|s| {
        let seg = &t[s * PER_SEGMENT..(s + 1) * PER_SEGMENT];
        (0..PER_SEGMENT)
            .min_by(|&a, &b| seg[a].total_cmp(&seg[b]))
            .unwrap_or(0)
    })
}

fn free_channels(z: &[usize; SEGMENTS]) -> [usize; FREE] {
    let mut out = [0; FREE];
    let mut k = 0;
    for (s, &zb) in z.iter().enumerate() {
        for b in (0..PER_SEGMENT).filter(|&b| b != zb) {
            out[k] = s * PER_SEGMENT + b;
            k += 1;
        }
    }
    out
}

fn dist(a: &Times, b: &Times) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt()
}

struct Problem<'a> {
    gp: &'a Gp,
    target: &'a IkTarget,
    t_hi: f64,
}

type Res = SVector<f64, OUT>;

impl Problem<'_> {
    /// Residual (mm-equivalents; unused rows zero) and optionally its Jacobian.
    fn residual(&self, t: &Times, jac: bool) -> (Res, Option<SMatrix<f64, OUT, CHANNELS>>) {
        let (o, j) = self.gp.eval(t, jac);
        let mut r = Res::zeros();
        let mut rows = [0.0; OUT];
        for c in 0..3 {
            r[c] = o[c] - self.target.position_mm[c];
            rows[c] = 1.0;
        }
        if let Some(q) = self.target.orientation {
            let qt = [q.w, q.i, q.j, q.k];
            let dot: f64 = (0..4).map(|k| qt[k] * o[3 + k]).sum();
            let sign = if dot < 0.0 { -1.0 } else { 1.0 };
            let w = 2.0f64.to_degrees() * self.target.mm_per_deg;
            for k in 0..4 {
                r[3 + k] = w * (o[3 + k] - sign * qt[k]);
                rows[3 + k] = w;
            }
        }
        let j = j.map(|j| SMatrix::from_fn(|c, d| rows[c] * j[c][d]));
        (r, j)
    }

    /// Bounded Levenberg–Marquardt over the free channels from `start`.
    fn descend(&self, start: &Times, iterations: usize) -> (Times, f64) {
        let free = free_channels(&zero_pattern(start));
        let mut x = [0.0; CHANNELS];
        for &c in &free {
            x[c] = start[c].clamp(0.0, self.t_hi);
        }
        let (mut r, mut j) = self.residual(&x, true);
        let mut cost = r.norm_squared();
        let mut lambda = 1e-3;
        for _ in 0..iterations {
            let Some(jf) = j.map(|j| SMatrix::<f64, OUT, FREE>::from_fn(|a, b| j[(a, free[b])]))
            else {
                break;
            };
            let g = jf.transpose() * r;
            let a = jf.transpose() * jf;
            // bounds: a variable held at a bound the gradient pushes past stays there
            let mut active = [false; FREE];
            for k in 0..FREE {
                let v = x[free[k]];
                active[k] = (v <= 0.0 && g[k] > 0.0) || (v >= self.t_hi && g[k] < 0.0);
            }
            let mut accepted = false;
            for _ in 0..6 {
                let mut m = a;
                let mut rhs = -g;
                for k in 0..FREE {
                    m[(k, k)] += lambda * (a[(k, k)] + 1e-6);
                    if active[k] {
                        m.row_mut(k).fill(0.0);
                        m.column_mut(k).fill(0.0);
                        m[(k, k)] = 1.0;
                        rhs[k] = 0.0;
                    }
                }
                let Some(step) = m.cholesky().map(|c| c.solve(&rhs)) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut xn = x;
                for k in 0..FREE {
                    xn[free[k]] = (x[free[k]] + step[k]).clamp(0.0, self.t_hi);
                }
                // The trial's Jacobian too: most steps are accepted, and then
                // it is the next iteration's.
                let (rn, jn) = self.residual(&xn, true);
                let cn = rn.norm_squared();
                if cn < cost {
                    let moved = dist(&xn, &x);
                    x = xn;
                    (r, j) = (rn, jn);
                    cost = cn;
                    lambda = (lambda / 3.0).max(1e-9);
                    accepted = moved > 1e-3;
                    break;
                }
                lambda *= 4.0;
            }
            if !accepted || cost < 1e-6 {
                break;
            }
        }
        (x, cost)
    }
}

/// Solves for `target`; `None` for an empty table. `t_hi` bounds every time.
pub fn solve(
    table: &Table,
    gp: &Gp,
    target: &IkTarget,
    current: Option<&Times>,
    t_hi: f64,
    opts: &IkOptions,
) -> Option<IkSolution> {
    let p = Problem { gp, target, t_hi };
    let mut cands = table.nearest_position(&target.position_mm, opts.candidates);
    if cands.is_empty() {
        return None;
    }
    if let Some(q) = target.orientation {
        for c in cands.iter_mut() {
            let e = &table.entries()[c.0];
            let ang = angle_between_deg(&quat_from_wxyz(e.quaternion_wxyz), &q);
            c.1 += ang * target.mm_per_deg;
        }
        cands.sort_by(|a, b| a.1.total_cmp(&b.1));
    }
    let times = |row: usize| table.entries()[row].times_ms;
    let branch_radius = 0.35 * t_hi;
    let mut starts: Vec<Times> = Vec::new();
    if let Some(cur) = current {
        starts.push(*cur);
    }
    let mut seeds: Vec<Times> = Vec::new();
    for &(row, _) in &cands {
        if starts.len() >= opts.starts + usize::from(current.is_some()) {
            break;
        }
        let seed = times(row);
        if seeds.iter().any(|s| dist(s, &seed) < 0.5 * branch_radius) {
            continue;
        }
        let pattern = zero_pattern(&seed);
        let branch: Vec<(usize, f64)> = cands
            .iter()
            .copied()
            .filter(|&(r, _)| {
                let t = times(r);
                zero_pattern(&t) == pattern && dist(&t, &seed) < branch_radius
            })
            .take(crate::paper::K)
            .collect();
        let w = crate::paper::idw(&branch);
        let mut start = [0.0; CHANNELS];
        for (&(r, _), wi) in branch.iter().zip(&w) {
            for (s, t) in start.iter_mut().zip(times(r)) {
                *s += wi * t;
            }
        }
        seeds.push(seed);
        starts.push(start);
    }
    // Score: predicted error plus the model's own uncertainty there (its
    // predictive standard deviation, mm), so a solution where the model
    // extrapolates does not win on a flattering prediction.
    let scale = gp.position_std();
    let sols: Vec<(Times, f64)> = starts
        .iter()
        .map(|s| {
            let (t, cost) = p.descend(s, opts.iterations);
            let var = gp.local_variance(&gp.scaled(&t));
            (
                t,
                cost.sqrt() + opts.uncertainty_weight * var.sqrt() * scale,
            )
        })
        .collect();
    let best = sols.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let good = sols.iter().filter(|s| s.1 <= best + opts.prefer_within_mm);
    let chosen = match current {
        Some(cur) => good.min_by(|a, b| dist(&a.0, cur).total_cmp(&dist(&b.0, cur))),
        None => good.min_by(|a, b| a.1.total_cmp(&b.1)),
    }?;
    let times_ms = chosen.0;
    let predicted = to_pose(&gp.eval(&times_ms, false).0);
    let error_mm = paul_common::geometry::distance_mm(predicted.position_mm, target.position_mm);
    let error_deg = target
        .orientation
        .map(|q| angle_between_deg(&quat_from_wxyz(predicted.quaternion_wxyz), &q));
    let reachable = error_mm <= opts.reach_tolerance_mm
        && error_deg.is_none_or(|d| d <= opts.reach_tolerance_deg);
    Some(IkSolution {
        times_ms,
        predicted,
        error_mm,
        error_deg,
        reachable,
    })
}
