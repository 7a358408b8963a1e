//! The synchronous solver: a table, its fitted model, and the request checks.
//! The zenoh service, `paulctl fk|ik|eval` in-process and the benchmark all
//! go through [`Solver`]; every bad request becomes an [`ErrorReply`] naming
//! the field and the fix.

use std::sync::Arc;

use paul_common::geometry::{quat_from_euler_zyx_deg, quat_from_wxyz};
use paul_common::msg::{
    ErrorKind, ErrorReply, FkJacobian, FkReply, FkRequest, IkReply, IkRequest, Method, Pose,
    SolverInfo,
};

use crate::gp::Gp;
use crate::gp_fit::FitOptions;
use crate::ik::{IkOptions, IkTarget};
use crate::table::{Table, Times, CHANNELS, PER_SEGMENT};
use crate::{paper, SolverError};

/// Limits and knobs.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverConfig {
    /// Requests' times must lie in `0..=t_max_ms` (the rig's).
    pub t_max_ms: f64,
    pub fit: FitOptions,
    pub ik: IkOptions,
    /// Default weight of orientation against position in IK, mm per degree.
    pub mm_per_deg: f64,
}

impl SolverConfig {
    pub fn new(t_max_ms: f64) -> Self {
        Self {
            t_max_ms,
            fit: FitOptions::default(),
            ik: IkOptions::default(),
            mm_per_deg: 1.0,
        }
    }
}

/// A table and its `default` model.
#[derive(Debug)]
pub struct Solver {
    pub cfg: SolverConfig,
    table: Table,
    gp: Option<Arc<Gp>>,
    load_error: Option<ErrorReply>,
}

fn bad(detail: String) -> ErrorReply {
    ErrorReply::bad_request(detail)
}

/// Checks a time vector: nine finite values in `0..=t_max`.
pub fn check_times(field: &str, v: &[f64], t_max: f64) -> Result<Times, ErrorReply> {
    if v.len() != CHANNELS {
        return Err(bad(format!(
            "field `{field}`: {} values, expected {CHANNELS} (one per channel, ms)",
            v.len()
        )));
    }
    let mut t = [0.0; CHANNELS];
    for (c, (&x, o)) in v.iter().zip(t.iter_mut()).enumerate() {
        if !x.is_finite() {
            return Err(bad(format!(
                "field `{field}`[{c}]: {x} is not a finite number"
            )));
        }
        if !(0.0..=t_max).contains(&x) {
            return Err(bad(format!(
                "field `{field}`[{c}]: {x} ms is outside 0..={t_max} ms (the rig's t_max_ms)"
            )));
        }
        *o = x;
    }
    Ok(t)
}

fn check_finite(field: &str, v: &[f64]) -> Result<(), ErrorReply> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(bad(format!(
            "field `{field}`[{i}]: {} is not a finite number",
            v[i]
        ))),
        None => Ok(()),
    }
}

impl Solver {
    /// A solver over `table`; call [`Solver::fit`] for the `default` model.
    pub fn new(cfg: SolverConfig, mut table: Table) -> Self {
        table.reindex();
        Self {
            cfg,
            table,
            gp: None,
            load_error: None,
        }
    }

    /// Remembers why the datasets did not load: queries on an empty table
    /// answer with it.
    pub fn set_load_error(&mut self, e: ErrorReply) {
        self.load_error = Some(e);
    }

    /// Fits the `default` model on the whole table.
    pub fn fit(&mut self) -> Result<(), SolverError> {
        self.gp = Some(Arc::new(Gp::fit(&self.table, &self.cfg.fit)?));
        Ok(())
    }

    /// Installs a model fitted elsewhere (the service refits in the background).
    pub fn set_model(&mut self, gp: Arc<Gp>) {
        self.gp = Some(gp);
    }

    pub fn model(&self) -> Option<&Arc<Gp>> {
        self.gp.as_ref()
    }

    pub fn table(&self) -> &Table {
        &self.table
    }

    /// Adds samples (live ones) and reindexes the table.
    pub fn table_mut(&mut self) -> &mut Table {
        &mut self.table
    }

    fn need_samples(&self) -> Result<(), ErrorReply> {
        if self.table.is_empty() {
            if let Some(e) = &self.load_error {
                return Err(e.clone());
            }
            return Err(ErrorReply::new(
                ErrorKind::Unavailable,
                "no samples loaded: give `[solver] datasets` in the rig file or --dataset FILE, \
                 or publish samples on <ns>/dataset/sample",
            ));
        }
        Ok(())
    }

    fn need_model(&self) -> Result<&Gp, ErrorReply> {
        self.gp.as_deref().ok_or_else(|| {
            ErrorReply::new(
                ErrorKind::Unavailable,
                "the `default` model is not fitted yet (it needs at least 2 samples); \
                 retry shortly or ask for \"method\":\"paper\"",
            )
        })
    }

    fn indices(&self, rows: &[usize]) -> Vec<u64> {
        rows.iter()
            .map(|&r| self.table.entries()[r].index)
            .collect()
    }

    /// Forward kinematics.
    pub fn fk(&self, req: &FkRequest) -> Result<FkReply, ErrorReply> {
        let t = check_times("times_ms", &req.times_ms, self.cfg.t_max_ms)?;
        let method = req.method.unwrap_or(Method::Default);
        if req.jacobian && method == Method::Paper {
            return Err(bad(
                "field `jacobian`: the paper's look-up (a weighted mean of the 3 nearest \
                 samples) has no derivative; ask \"method\":\"default\" (or leave `method` \
                 out) for the Jacobian"
                    .into(),
            ));
        }
        self.need_samples()?;
        let (pose, rows, jacobian) = match method {
            Method::Paper => {
                let (pose, rows) = paper::fk(&self.table, &t).ok_or_else(|| bad("empty".into()))?;
                (pose, rows, None)
            }
            Method::Default => {
                let gp = self.need_model()?;
                let rows = self.table.nearest_times(&t, paper::K);
                let rows = rows.iter().map(|r| r.0).collect();
                if req.jacobian {
                    let (pose, rates) = gp.pose_with_rates(&t);
                    let jacobian = FkJacobian {
                        position_mm_per_ms: rates.position_mm_per_ms.to_vec(),
                        rotation_deg_per_ms: rates.rotation_deg_per_ms.to_vec(),
                    };
                    (pose, rows, Some(jacobian))
                } else {
                    (gp.pose(&t), rows, None)
                }
            }
        };
        Ok(FkReply {
            position_mm: pose.position_mm,
            quaternion_wxyz: pose.quaternion_wxyz,
            euler_zyx_deg: pose.euler_zyx_deg,
            method,
            neighbours: self.indices(&rows),
            jacobian,
        })
    }

    /// The predicted pose of `times` by `method` (no checks; for evaluation).
    pub fn predict(&self, times: &Times, method: Method) -> Option<Pose> {
        match method {
            Method::Paper => paper::fk(&self.table, times).map(|p| p.0),
            Method::Default => self.gp.as_ref().map(|g| g.pose(times)),
        }
    }

    /// Inverse kinematics.
    pub fn ik(&self, req: &IkRequest) -> Result<IkReply, ErrorReply> {
        check_finite("position_mm", &req.position_mm)?;
        let orientation = match (req.quaternion_wxyz, req.euler_zyx_deg) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "give either `quaternion_wxyz` or `euler_zyx_deg`, not both".into(),
                ))
            }
            (Some(q), None) => {
                check_finite("quaternion_wxyz", &q)?;
                let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
                if n < 1e-6 {
                    return Err(bad(
                        "field `quaternion_wxyz`: the zero quaternion is no orientation".into(),
                    ));
                }
                Some(quat_from_wxyz(q))
            }
            (None, Some(e)) => {
                check_finite("euler_zyx_deg", &e)?;
                Some(quat_from_euler_zyx_deg(e))
            }
            (None, None) => None,
        };
        let current = match &req.current_times_ms {
            Some(c) => Some(check_times("current_times_ms", c, self.cfg.t_max_ms)?),
            None => None,
        };
        let mm_per_deg = req.mm_per_deg.unwrap_or(self.cfg.mm_per_deg);
        if !(mm_per_deg.is_finite() && mm_per_deg >= 0.0) {
            return Err(bad(format!(
                "field `mm_per_deg`: {mm_per_deg} must be a finite number ≥ 0"
            )));
        }
        self.need_samples()?;
        let method = req.method.unwrap_or(Method::Default);
        let t_hi = self.t_hi();
        let times = match method {
            Method::Paper => {
                let p =
                    paper::ik(&self.table, &req.position_mm).ok_or_else(|| bad("empty".into()))?;
                p.times_ms.map(|t| t.clamp(0.0, t_hi))
            }
            Method::Default => {
                let gp = self.need_model()?;
                let target = IkTarget {
                    position_mm: req.position_mm,
                    orientation,
                    mm_per_deg,
                };
                crate::ik::solve(
                    &self.table,
                    gp,
                    &target,
                    current.as_ref(),
                    t_hi,
                    &self.cfg.ik,
                )
                .ok_or_else(|| bad("empty".into()))?
                .times_ms
            }
        };
        let predicted = self
            .predict(&times, method)
            .ok_or_else(|| ErrorReply::new(ErrorKind::Internal, "no prediction"))?;
        let err = paul_common::geometry::distance_mm(predicted.position_mm, req.position_mm);
        let ang = orientation.map(|q| {
            paul_common::geometry::angle_between_deg(&quat_from_wxyz(predicted.quaternion_wxyz), &q)
        });
        let opts = &self.cfg.ik;
        Ok(IkReply {
            times_ms: times.to_vec(),
            predicted,
            predicted_error_mm: err,
            reachable: err <= opts.reach_tolerance_mm
                && ang.is_none_or(|a| a <= opts.reach_tolerance_deg),
            method,
        })
    }

    /// The largest time IK may answer: the rig's and the data's `t_max`.
    pub fn t_hi(&self) -> f64 {
        self.cfg.t_max_ms.min(self.table.t_max_ms())
    }

    /// `<ns>/solver/info`.
    pub fn info(&self) -> SolverInfo {
        SolverInfo {
            samples: self.table.len() as u64,
            datasets: self.table.datasets().to_vec(),
            t_max_ms: self.table.t_max_ms(),
            methods: vec![Method::Paper, Method::Default],
            model: self.gp.as_ref().map(|g| g.summary()),
            service: None,
        }
    }
}

/// Whether `t` inflates at most two bladders per segment.
pub fn within_policy(t: &Times) -> bool {
    t.chunks(PER_SEGMENT)
        .all(|s| s.iter().filter(|&&v| v > 0.0).count() < PER_SEGMENT)
}

/// Whether a table of `rows` whose model saw `fitted` rows should be refitted:
/// at least 20 new samples and 10 % more than the model saw.
pub fn refit_due(rows: usize, fitted: usize) -> bool {
    rows >= 2 && rows >= fitted + 20.max(fitted / 10)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;
    use paul_common::geometry::quat_from_wxyz;
    use paul_twin::generator::{Generator, GeneratorConfig};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A solver on `n` generated samples, its model fitted with at most
    /// `basis` rows (fewer than `n`: the projected model).
    fn small(n: u64, basis: usize) -> Solver {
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
        let table = Table::from_samples(None, &samples).expect("table");
        let mut cfg = SolverConfig::new(1000.0);
        cfg.fit.iterations = 10;
        cfg.fit.basis = basis;
        let mut s = Solver::new(cfg, table);
        s.fit().expect("fit");
        assert_eq!(s.model().expect("model").is_projected(), basis < n as usize);
        s
    }

    fn req(times_ms: Vec<f64>, method: Option<Method>, jacobian: bool) -> FkRequest {
        FkRequest {
            times_ms,
            method,
            jacobian,
        }
    }

    fn rotation(r: &FkReply) -> UnitQuaternion<f64> {
        quat_from_wxyz(r.quaternion_wxyz)
    }

    /// The largest difference between the analytic Jacobian and central
    /// differences of `fk`, relative to the Jacobian's largest entry, over
    /// position and rotation separately.
    fn worst_errors(s: &Solver, t: &[f64]) -> (f64, f64) {
        let r = s.fk(&req(t.to_vec(), None, true)).expect("fk");
        let plain = s.fk(&req(t.to_vec(), None, false)).expect("fk");
        assert_eq!(plain.jacobian, None);
        assert_eq!(
            (r.position_mm, r.quaternion_wxyz),
            (plain.position_mm, plain.quaternion_wxyz),
            "the pose does not depend on the Jacobian's being asked"
        );
        let jac = r.jacobian.expect("the Jacobian asked for");
        assert_eq!(jac.position_mm_per_ms.len(), CHANNELS);
        assert_eq!(jac.rotation_deg_per_ms.len(), CHANNELS);
        let h = 1e-2;
        let (mut dp, mut dr, mut sp, mut sr) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for c in 0..CHANNELS {
            let (mut lo, mut hi) = (t.to_vec(), t.to_vec());
            lo[c] -= h;
            hi[c] += h;
            let (l, u) = (
                s.fk(&req(lo, None, false)).expect("fk"),
                s.fk(&req(hi, None, false)).expect("fk"),
            );
            let turn = (rotation(&u) * rotation(&l).inverse()).scaled_axis();
            for i in 0..3 {
                let fp = (u.position_mm[i] - l.position_mm[i]) / (2.0 * h);
                let fr = turn[i].to_degrees() / (2.0 * h);
                dp = dp.max((jac.position_mm_per_ms[c][i] - fp).abs());
                dr = dr.max((jac.rotation_deg_per_ms[c][i] - fr).abs());
                sp = sp.max(fp.abs());
                sr = sr.max(fr.abs());
            }
        }
        assert!(
            sp > 1e-3 && sr > 1e-4,
            "a flat model: {sp} mm/ms, {sr} deg/ms"
        );
        (dp / sp, dr / sr)
    }

    #[test]
    fn fk_jacobian_matches_central_differences() {
        for (n, basis) in [(160, 2000), (240, 120)] {
            let s = small(n, basis);
            let mut rng = ChaCha8Rng::seed_from_u64(11);
            let (mut wp, mut wr) = (0.0f64, 0.0f64);
            for _ in 0..8 {
                let t: Vec<f64> = (0..CHANNELS).map(|_| rng.gen_range(20.0..980.0)).collect();
                let (ep, er) = worst_errors(&s, &t);
                wp = wp.max(ep);
                wr = wr.max(er);
            }
            println!(
                "{n} samples, basis {}: Jacobian against central differences, \
                 max relative error position {wp:.2e}, rotation {wr:.2e}",
                s.model().expect("model").summary().basis
            );
            assert!(wp < 1e-6 && wr < 1e-6, "position {wp:e}, rotation {wr:e}");
        }
    }

    #[test]
    fn fk_jacobian_timing() {
        // Printed, never asserted (tests do not assert on speed).
        let s = small(200, 2000);
        let t = vec![200.0, 0.0, 500.0, 0.0, 300.0, 100.0, 700.0, 0.0, 50.0];
        for jacobian in [false, true] {
            let r = req(t.clone(), None, jacobian);
            let _ = s.fk(&r);
            let n = 2000;
            let start = std::time::Instant::now();
            for _ in 0..n {
                std::hint::black_box(s.fk(std::hint::black_box(&r)).expect("fk"));
            }
            println!(
                "fk on {} samples, jacobian {jacobian}: {:.1} µs a query",
                s.table().len(),
                start.elapsed().as_secs_f64() * 1e6 / n as f64
            );
        }
    }

    #[test]
    fn fk_jacobian_is_refused_by_the_paper_and_before_the_fit() {
        let s = small(40, 2000);
        let t = vec![100.0; CHANNELS];
        let e = s
            .fk(&req(t.clone(), Some(Method::Paper), true))
            .unwrap_err();
        assert_eq!(e.error, ErrorKind::BadRequest);
        assert!(
            e.detail.contains("`jacobian`")
                && e.detail.contains("no derivative")
                && e.detail.contains("\"method\":\"default\""),
            "{}",
            e.detail
        );
        // The paper without it, and the default with it, answer.
        let p = s.fk(&req(t.clone(), Some(Method::Paper), false)).unwrap();
        assert_eq!(p.jacobian, None);
        let d = s.fk(&req(t.clone(), Some(Method::Default), true)).unwrap();
        assert!(d.jacobian.is_some());
        // Not fitted yet: the FK's own `unavailable`.
        let unfitted = Solver::new(s.cfg.clone(), s.table().clone());
        let e = unfitted.fk(&req(t.clone(), None, true)).unwrap_err();
        let plain = unfitted.fk(&req(t, None, false)).unwrap_err();
        assert_eq!(e, plain);
        assert_eq!(e.error, ErrorKind::Unavailable);
    }
}
