//! The paper's validation (§5.3), for both methods in one run on the same
//! data: FK error on held-out samples, and IK: each held-out pose as target,
//! solved, the answer run on a rig (a closure: the simulated physics
//! in-process, or the rig over zenoh) and the reached position measured.

use paul_common::geometry::distance_mm;
use paul_common::msg::{
    DatasetSample, ErrorStats, EvalReport, IkRequest, Method, MethodEval, Vec3,
};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::solver::check_times;
use crate::table::Times;
use crate::Solver;

/// Runs a time vector on a rig and returns the reached position, mm.
pub type Runner<'a> = &'a mut dyn FnMut(&[f64]) -> Option<Vec3>;

/// Mean, median, standard deviation (population) and maximum.
pub fn stats(errors: &[f64]) -> ErrorStats {
    ErrorStats::of(errors)
}

/// Shuffles `samples` with `seed` and holds the last `holdout` out:
/// `(train, test)`.
pub fn split(
    samples: &[DatasetSample],
    holdout: usize,
    seed: u64,
) -> (Vec<DatasetSample>, Vec<DatasetSample>) {
    let mut all = samples.to_vec();
    all.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let cut = all.len().saturating_sub(holdout);
    let test = all.split_off(cut);
    (all, test)
}

/// A sample's times, ms.
pub fn times_of(s: &DatasetSample) -> Option<Times> {
    let ms: Vec<f64> = s.times_pct.iter().map(|p| p * s.t_max_ms / 100.0).collect();
    check_times("times", &ms, s.t_max_ms).ok()
}

/// FK position errors of `method` on `test`, mm.
pub fn fk_errors(solver: &Solver, test: &[DatasetSample], method: Method) -> Vec<f64> {
    test.iter()
        .filter_map(|s| {
            let p = solver.predict(&times_of(s)?, method)?;
            Some(distance_mm(p.position_mm, s.position_mm))
        })
        .collect()
}

/// IK on each held-out position: solved by `method`, run by `run`, error
/// between target and reached, mm; and how many answers were flagged unreachable.
pub fn ik_errors(
    solver: &Solver,
    test: &[DatasetSample],
    method: Method,
    run: Runner<'_>,
) -> (Vec<f64>, usize) {
    let mut errors = Vec::new();
    let mut unreachable = 0;
    for s in test {
        let req = IkRequest {
            position_mm: s.position_mm,
            quaternion_wxyz: None,
            euler_zyx_deg: None,
            current_times_ms: None,
            method: Some(method),
            mm_per_deg: None,
        };
        let Ok(reply) = solver.ik(&req) else { continue };
        unreachable += usize::from(!reply.reachable);
        if let Some(reached) = run(&reply.times_ms) {
            errors.push(distance_mm(reached, s.position_mm));
        }
    }
    (errors, unreachable)
}

/// Both figures for each of `methods`; IK only when `run` is given and ran
/// at least one answer.
pub fn evaluate(
    solver: &Solver,
    train: usize,
    test: &[DatasetSample],
    methods: &[Method],
    mut run: Option<Runner<'_>>,
    pose_source: &str,
) -> EvalReport {
    let methods = methods
        .iter()
        .map(|&m| {
            let fk = stats(&fk_errors(solver, test, m));
            let (ik, unreachable) = match run.as_deref_mut() {
                Some(r) => {
                    // No figures at all when no answer could be run.
                    let (e, u) = ik_errors(solver, test, m, r);
                    ((!e.is_empty()).then(|| stats(&e)), u)
                }
                None => (None, 0),
            };
            MethodEval {
                method: m,
                fk_mm: fk,
                ik_mm: ik,
                ik_unreachable: unreachable,
            }
        })
        .collect();
    EvalReport {
        train,
        holdout: test.len(),
        t_max_ms: solver.table().t_max_ms(),
        pose_source: pose_source.to_string(),
        methods,
    }
}

/// The report as the paper gives it: mean, median, std per method.
pub fn format_report(r: &EvalReport) -> String {
    let mut out = format!(
        "{} training samples, {} held out, t_max {} ms, reached poses from {}\n",
        r.train, r.holdout, r.t_max_ms, r.pose_source
    );
    let line = |what: &str, m: Method, s: &ErrorStats| {
        format!(
            "{what} {:<7} mean {:7.2} mm  median {:7.2} mm  std {:7.2} mm  max {:7.2} mm  (n={})\n",
            format!("{m:?}").to_lowercase(),
            s.mean,
            s.median,
            s.std,
            s.max,
            s.count
        )
    };
    for m in &r.methods {
        out += &line("FK", m.method, &m.fk_mm);
    }
    for m in &r.methods {
        if let Some(ik) = &m.ik_mm {
            out += &line("IK", m.method, ik);
        }
    }
    out
}
