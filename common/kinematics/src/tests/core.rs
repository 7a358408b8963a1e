//! The core against the shipped simulated dataset and the simulated physics.

use std::path::PathBuf;
use std::sync::OnceLock;

use paul_common::msg::{DatasetSample, ErrorKind, FkRequest, IkRequest, Method};
use paul_twin::generator::{Generator, GeneratorConfig};

use crate::eval::{self, split, times_of};
use crate::paper;
use crate::solver::within_policy;
use crate::table::linear_nearest_times;
use crate::{load_table, Solver, SolverConfig, SolverError, Table};

fn shipped() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../recordings/sim-1200.mcap")
}

fn samples() -> &'static Vec<DatasetSample> {
    static S: OnceLock<Vec<DatasetSample>> = OnceLock::new();
    S.get_or_init(|| {
        paul_common::dataset::read_dataset(shipped())
            .expect("shipped dataset")
            .samples
    })
}

/// 600 training samples, 40 held out, model fitted.
fn fitted() -> &'static (Solver, Vec<DatasetSample>) {
    static S: OnceLock<(Solver, Vec<DatasetSample>)> = OnceLock::new();
    S.get_or_init(|| {
        let (train, test) = split(samples(), 40, 3);
        let table = Table::from_samples(None, &train[..600]).unwrap();
        let mut s = Solver::new(SolverConfig::new(1000.0), table);
        s.fit().unwrap();
        (s, test)
    })
}

fn physics() -> Generator {
    let arm = paul_twin::physics::Arm::new(&paul_common::config::SimParams::default(), 3).unwrap();
    Generator::new(
        arm,
        GeneratorConfig {
            noise_mm: 0.0,
            ..GeneratorConfig::default()
        },
    )
}

fn ik_req(position_mm: [f64; 3], method: Method) -> IkRequest {
    IkRequest {
        position_mm,
        quaternion_wxyz: None,
        euler_zyx_deg: None,
        current_times_ms: None,
        method: Some(method),
        mm_per_deg: None,
    }
}

#[test]
fn trees_agree_with_a_linear_scan() {
    let table = Table::from_samples(None, samples()).unwrap();
    let probe = times_of(&samples()[5]).unwrap().map(|t| t * 0.9 + 3.0);
    let tree = table.nearest_times(&probe, 5);
    let scan = linear_nearest_times(table.entries(), &probe, 5);
    assert_eq!(tree.len(), 5);
    for (a, b) in tree.iter().zip(&scan) {
        assert!((a.1 - b.1).abs() < 1e-6, "{tree:?} vs {scan:?}");
    }
}

#[test]
fn paper_fk_returns_an_exact_match_and_blends_otherwise() {
    let table = Table::from_samples(None, samples()).unwrap();
    let s = &samples()[17];
    let (pose, rows) = paper::fk(&table, &times_of(s).unwrap()).unwrap();
    assert_eq!(table.entries()[rows[0]].index, s.index);
    assert!(paul_common::geometry::distance_mm(pose.position_mm, s.position_mm) < 1e-9);
    let w = paper::idw(&[(0, 1.0), (1, 3.0), (2, 3.0)]);
    assert!((w[0] - 0.6).abs() < 1e-12 && (w[1] - 0.2).abs() < 1e-12);
}

#[test]
fn paper_ik_raw_mean_breaks_the_policy_and_the_answer_does_not() {
    let (train, test) = split(samples(), 200, 9);
    let table = Table::from_samples(None, &train).unwrap();
    let mut violating = 0;
    for s in &test {
        let p = paper::ik(&table, &s.position_mm).unwrap();
        violating += usize::from(p.raw_mean_violates_policy());
        assert!(within_policy(&p.times_ms), "{:?}", p.times_ms);
    }
    let share = violating as f64 / test.len() as f64;
    eprintln!(
        "paper IK: raw mean inflates 3 bladders of a segment for {:.1} % of targets",
        100.0 * share
    );
    assert!(share > 0.8, "{share}");
}

#[test]
fn default_fk_beats_the_paper_on_held_out_samples() {
    let (solver, test) = fitted();
    let paper = eval::stats(&eval::fk_errors(solver, test, Method::Paper));
    let default = eval::stats(&eval::fk_errors(solver, test, Method::Default));
    eprintln!(
        "FK 600 samples: paper {:.2} mm, default {:.2} mm",
        paper.mean, default.mean
    );
    assert!(default.mean < 0.5 * paper.mean, "{default:?} vs {paper:?}");
}

#[test]
fn default_ik_stays_in_the_policy_and_beats_the_paper_on_the_physics() {
    let (solver, test) = fitted();
    let mut gen = physics();
    let mut run = |t: &[f64]| Some(gen.measure(t).position_mm);
    let (paper, _) = eval::ik_errors(solver, &test[..15], Method::Paper, &mut run);
    let (default, _) = eval::ik_errors(solver, &test[..15], Method::Default, &mut run);
    let (p, d) = (eval::stats(&paper), eval::stats(&default));
    eprintln!(
        "IK 600 samples on the physics: paper {:.2} mm, default {:.2} mm",
        p.mean, d.mean
    );
    assert!(d.mean < 0.6 * p.mean, "{d:?} vs {p:?}");
    for s in &test[..15] {
        let r = solver.ik(&ik_req(s.position_mm, Method::Default)).unwrap();
        let t: [f64; 9] = r.times_ms.clone().try_into().unwrap();
        assert!(within_policy(&t), "{t:?}");
        assert!(t.iter().all(|&v| (0.0..=1000.0).contains(&v)));
    }
}

#[test]
fn ik_prefers_the_solution_nearest_the_current_state() {
    let (solver, test) = fitted();
    let target = test[0].position_mm;
    let free = solver.ik(&ik_req(target, Method::Default)).unwrap();
    let cur = free.times_ms.clone();
    let mut req = ik_req(target, Method::Default);
    req.current_times_ms = Some(cur.clone());
    let near = solver.ik(&req).unwrap();
    let d: f64 = near
        .times_ms
        .iter()
        .zip(&cur)
        .map(|(a, b)| (a - b).powi(2))
        .sum();
    assert!(
        d.sqrt() < 50.0,
        "moved {} ms from the current state",
        d.sqrt()
    );
    assert!(near.predicted_error_mm <= free.predicted_error_mm + 1.5);
}

#[test]
fn far_targets_get_the_nearest_pose_flagged() {
    let (solver, _) = fitted();
    let r = solver
        .ik(&ik_req([5000.0, 0.0, -390.0], Method::Default))
        .unwrap();
    assert!(!r.reachable);
    assert!(r.predicted_error_mm > 1000.0);
    let r = solver
        .ik(&ik_req([5000.0, 0.0, -390.0], Method::Paper))
        .unwrap();
    assert!(!r.reachable);
}

#[test]
fn orientation_targets_are_weighed() {
    let (solver, test) = fitted();
    let s = &test[1];
    let mut req = ik_req(s.position_mm, Method::Default);
    req.quaternion_wxyz = Some(s.quaternion_wxyz);
    req.mm_per_deg = Some(2.0);
    let r = solver.ik(&req).unwrap();
    let ang = paul_common::geometry::angle_between_deg(
        &paul_common::geometry::quat_from_wxyz(r.predicted.quaternion_wxyz),
        &paul_common::geometry::quat_from_wxyz(s.quaternion_wxyz),
    );
    assert!(ang < 5.0 && r.predicted_error_mm < 10.0, "{ang} deg, {r:?}");
}

#[test]
fn bad_requests_name_the_problem() {
    let (solver, _) = fitted();
    let fk = |t: Vec<f64>| {
        solver
            .fk(&FkRequest {
                times_ms: t,
                method: None,
                jacobian: false,
            })
            .unwrap_err()
    };
    assert!(fk(vec![0.0; 8]).detail.contains("8 values"));
    let mut nan = vec![0.0; 9];
    nan[3] = f64::NAN;
    assert!(fk(nan).detail.contains("`times_ms`[3]"));
    let mut hi = vec![0.0; 9];
    hi[0] = 1500.0;
    let e = fk(hi);
    assert_eq!(e.error, ErrorKind::BadRequest);
    assert!(e.detail.contains("outside 0..=1000"), "{}", e.detail);
    let mut req = ik_req([f64::INFINITY, 0.0, 0.0], Method::Default);
    assert!(solver.ik(&req).unwrap_err().detail.contains("position_mm"));
    req.position_mm = [0.0, 0.0, -380.0];
    req.quaternion_wxyz = Some([1.0, 0.0, 0.0, 0.0]);
    req.euler_zyx_deg = Some([0.0; 3]);
    assert!(solver.ik(&req).unwrap_err().detail.contains("either"));
    req.euler_zyx_deg = None;
    req.current_times_ms = Some(vec![-1.0; 9]);
    assert!(solver
        .ik(&req)
        .unwrap_err()
        .detail
        .contains("current_times_ms"));
    let empty = Solver::new(SolverConfig::new(1000.0), Table::new(None));
    let e = empty.fk(&FkRequest {
        times_ms: vec![0.0; 9],
        method: Some(Method::Paper),
        jacobian: false,
    });
    assert_eq!(e.unwrap_err().error, ErrorKind::Unavailable);
}

#[test]
fn missing_foreign_and_non_mcap_datasets_are_refused() {
    let dir = std::env::temp_dir().join(format!("paul-solver-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("nope.mcap");
    assert!(matches!(
        load_table(&[missing], None),
        Err(SolverError::Missing(_))
    ));
    let junk = dir.join("junk.mcap");
    std::fs::write(&junk, b"not an mcap file at all").unwrap();
    assert!(matches!(
        load_table(&[junk], None),
        Err(SolverError::Read(..))
    ));
    let foreign = load_table(&[shipped()], Some("another-rig".into()));
    assert!(
        matches!(foreign, Err(SolverError::ForeignSample { .. })),
        "{foreign:?}"
    );
    let ok = load_table(&[shipped()], Some("sim-paul".into())).unwrap();
    assert_eq!(ok.len(), 1200);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn suggestions_follow_the_papers_rules() {
    let (solver, _) = fitted();
    let req = paul_common::msg::SuggestRequest {
        count: 20,
        t_max_ms: Some(600.0),
    };
    let r = crate::suggest::suggest(solver, &req, 1).unwrap();
    assert_eq!(r.times_ms.len(), 20);
    assert_eq!(r.strategy, crate::suggest::STRATEGY);
    for t in &r.times_ms {
        let t: [f64; 9] = t.clone().try_into().unwrap();
        assert!(within_policy(&t) && t.iter().all(|&v| (0.0..600.0).contains(&v)));
    }
    let bad = paul_common::msg::SuggestRequest {
        count: 0,
        t_max_ms: None,
    };
    assert!(crate::suggest::suggest(solver, &bad, 1).is_err());
}

#[test]
fn a_table_past_the_exact_gp_is_projected_and_solves_fk_and_ik() {
    // A table past the exact GP's size: 3 200 samples labelled by the fitted
    // model itself, so the projected model's answers can be checked against it.
    let (small, _) = fitted();
    let model = small.model().unwrap();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(9);
    let mut base = samples()[0].clone();
    let big: Vec<DatasetSample> = (0..3200u64)
        .map(|i| {
            let t = crate::suggest::draw(&mut rng, 1000.0);
            let p = model.pose(&t);
            base.index = i;
            base.times_pct = t.iter().map(|v| v / 10.0).collect();
            base.position_mm = p.position_mm;
            base.quaternion_wxyz = p.quaternion_wxyz;
            base.euler_zyx_deg = p.euler_zyx_deg;
            base.clone()
        })
        .collect();
    let mut s = Solver::new(
        SolverConfig::new(1000.0),
        Table::from_samples(None, &big).unwrap(),
    );
    s.fit().unwrap();
    let gp = s.model().unwrap();
    assert!(gp.is_projected());
    // FK follows the model that labelled the table, away from its rows too.
    let misses: Vec<f64> = (0..50)
        .map(|_| {
            let t = crate::suggest::draw(&mut rng, 1000.0);
            paul_common::geometry::distance_mm(gp.pose(&t).position_mm, model.pose(&t).position_mm)
        })
        .collect();
    let worst = misses.iter().cloned().fold(0.0, f64::max);
    eprintln!(
        "projected FK: mean {:.3} mm, worst {worst:.3} from the labelling model",
        misses.iter().sum::<f64>() / 50.0
    );
    assert!(worst < 0.5, "{misses:?}");
    // IK lands where it says, inside the policy.
    for target in &big[..5] {
        let r = s.ik(&ik_req(target.position_mm, Method::Default)).unwrap();
        let t: [f64; 9] = r.times_ms.clone().try_into().unwrap();
        assert!(within_policy(&t), "{t:?}");
        let reached = model.pose(&t).position_mm;
        let miss = paul_common::geometry::distance_mm(reached, target.position_mm);
        assert!(
            miss < 0.5 && r.predicted_error_mm < 0.5,
            "{miss:.2} mm, reply {r:?}"
        );
        eprintln!(
            "projected IK: {miss:.3} mm from the target, predicted {:.3}",
            r.predicted_error_mm
        );
    }
}
