//! The solver's accuracy figures on generated datasets (the direct generator,
//! the same path as `paulctl dataset generate`, 0.3 mm sphere noise): FK and
//! IK, `paper` and `default`, both on the same data in the same run; IK
//! answers executed on the simulated physics in-process (noise-free, from
//! zero, as the dataset's samples were) and the reached tip measured.
//!
//! `cargo run --release -p paul-solver --example figures [-- quick]`, or only
//! the adaptive-sampling comparison: `... --example figures -- adaptive [seeds=0,1,2]`
//! (options: see [`AdaptiveRun`]).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use paul_common::config::SimParams;
use paul_common::msg::{DatasetSample, Method, SuggestRequest};
use paul_sim::generator::{Generator, GeneratorConfig};
use paul_sim::physics::Arm;
use paul_solver::eval::{self, stats};
use paul_solver::suggest::SuggestOptions;
use paul_solver::{Solver, SolverConfig, Table};

fn generator(t_max_ms: f64, seed: u64, noise_mm: f64) -> Generator {
    let arm = Arm::new(&SimParams::default(), 3).expect("default arm");
    Generator::new(
        arm,
        GeneratorConfig {
            rig: "sim-paul".into(),
            t_max_ms,
            samples: None,
            noise_mm,
            seed,
            ..GeneratorConfig::default()
        },
    )
}

fn generate(n: usize, t_max_ms: f64, seed: u64) -> Vec<DatasetSample> {
    generator(t_max_ms, seed, 0.3).take(n).collect()
}

fn fit(train: &[DatasetSample], t_max_ms: f64) -> Solver {
    let table = Table::from_samples(None, train).expect("table");
    let mut s = Solver::new(SolverConfig::new(t_max_ms), table);
    let t0 = std::time::Instant::now();
    s.fit().expect("fit");
    eprintln!(
        "  fitted {} samples in {:.1} s",
        train.len(),
        t0.elapsed().as_secs_f64()
    );
    s
}

/// FK and IK mean errors (mm) of both methods: (fk paper, fk default, ik paper, ik default).
fn figures(solver: &Solver, test: &[DatasetSample], t_max_ms: f64) -> [f64; 4] {
    let mut phys = generator(t_max_ms, 99, 0.0);
    let mut run = |t: &[f64]| Some(phys.measure(t).position_mm);
    let fkp = stats(&eval::fk_errors(solver, test, Method::Paper));
    let fkd = stats(&eval::fk_errors(solver, test, Method::Default));
    let (ikp, _) = eval::ik_errors(solver, test, Method::Paper, &mut run);
    let (ikd, unreachable) = eval::ik_errors(solver, test, Method::Default, &mut run);
    let (ikp, ikd) = (stats(&ikp), stats(&ikd));
    // The floor: each held-out sample's own times run again (repeatability
    // of the physics plus the dataset's measurement noise).
    let floor: Vec<f64> = test
        .iter()
        .filter_map(|s| {
            let t = eval::times_of(s)?;
            Some(paul_common::geometry::distance_mm(run(&t)?, s.position_mm))
        })
        .collect();
    println!(
        "  IK floor (held-out sample's own times re-run): mean {:.2} mm",
        stats(&floor).mean
    );
    for (what, s) in [
        ("FK paper  ", fkp),
        ("FK default", fkd),
        ("IK paper  ", ikp),
        ("IK default", ikd),
    ] {
        println!(
            "  {what} mean {:6.2} mm  median {:6.2}  std {:6.2}  max {:6.2}  (n={})",
            s.mean, s.median, s.std, s.max, s.count
        );
    }
    println!(
        "  ratios: FK default/paper {:.3}, IK default/paper {:.3}; IK default flagged unreachable: {unreachable}",
        fkd.mean / fkp.mean,
        ikd.mean / ikp.mean
    );
    [fkp.mean, fkd.mean, ikp.mean, ikd.mean]
}

fn main() {
    if std::env::args().any(|a| a == "adaptive") {
        adaptive(&AdaptiveRun::from_args());
        return;
    }
    let quick = std::env::args().any(|a| a == "quick");
    let holdout = 40;
    for t_max in [1000.0, 600.0] {
        println!("== t_max {t_max} ms: 1146 training samples, {holdout} held out (seed 1)");
        let all = generate(1146 + holdout, t_max, 1);
        let (train, test) = eval::split(&all, holdout, 5);
        let s = fit(&train, t_max);
        figures(&s, &test, t_max);
        if quick {
            return;
        }
    }
    println!("== data scaling, t_max 1000 ms, the same {holdout} held-out samples");
    let test = generate(holdout, 1000.0, 777);
    let mut rows = Vec::new();
    for mult in [1usize, 2, 4, 10] {
        let n = 1146 * mult;
        println!("-- {n} training samples ({mult}x)");
        let train = generate(n, 1000.0, 1000 + mult as u64);
        let s = fit(&train, 1000.0);
        rows.push((n, figures(&s, &test, 1000.0)));
    }
    println!("samples | FK paper | FK default | IK paper | IK default  (mean mm)");
    for (n, f) in &rows {
        println!(
            "{n:7} | {:8.2} | {:10.2} | {:8.2} | {:10.2}",
            f[0], f[1], f[2], f[3]
        );
    }
    adaptive(&AdaptiveRun::from_args());
}

/// `test`'s times run again on the physics without flow or sphere noise.
fn noise_free_truth(test: &[DatasetSample], t_max_ms: f64) -> Vec<DatasetSample> {
    let params = SimParams {
        flow_noise: 0.0,
        ..SimParams::default()
    };
    let arm = Arm::new(&params, 3).expect("default arm");
    let mut g = Generator::new(
        arm,
        GeneratorConfig {
            rig: "sim-paul".into(),
            t_max_ms,
            samples: None,
            noise_mm: 0.0,
            ..GeneratorConfig::default()
        },
    );
    test.iter()
        .map(|s| g.measure(&eval::times_of(s).expect("times")))
        .collect()
}

/// How the adaptive comparison runs: `adaptive [seeds=0,1,2] [init=300]
/// [round=150] [total=1200] [cal=1] [near=0] [spread=0.5] [pool=10] [ref=1000]`.
struct AdaptiveRun {
    seeds: Vec<u64>,
    init: usize,
    round: usize,
    total: usize,
    opts: SuggestOptions,
}

impl AdaptiveRun {
    fn from_args() -> Self {
        let mut r = AdaptiveRun {
            seeds: vec![0, 1, 2],
            init: 300,
            round: 150,
            total: 1200,
            opts: SuggestOptions::default(),
        };
        for a in std::env::args().skip(1) {
            let Some((k, v)) = a.split_once('=') else {
                continue;
            };
            let f = || v.parse::<f64>().expect("a number");
            match k {
                "seeds" => r.seeds = v.split(',').map(|s| s.parse().expect("seed")).collect(),
                "init" => r.init = f() as usize,
                "round" => r.round = f() as usize,
                "total" => r.total = f() as usize,
                "cal" => r.opts.calibration = f(),
                "calk" => r.opts.calibration_k = f() as usize,
                "near" => r.opts.near_share = f(),
                "spread" => r.opts.near_spread = f(),
                "pool" => r.opts.pool_per_pick = f() as usize,
                "ref" => r.opts.reference = f() as usize,
                _ => panic!("unknown option {k}"),
            }
        }
        r
    }
}

/// `total` samples chosen in rounds by `suggest` (after `init` uniform ones)
/// against `total` uniform ones, FK error of the default model on the same
/// 300 uniform held-out samples; per seed and the mean ratio.
fn adaptive(run: &AdaptiveRun) {
    let t_max = 1000.0;
    let (init, round, total) = (run.init, run.round, run.total);
    println!(
        "== suggest: {total} adaptive ({init} uniform, then rounds of {round}) vs {total} uniform, {:?}",
        run.opts
    );
    let mut ratios = Vec::new();
    for &seed in &run.seeds {
        let test = generate(300, t_max, 4242 + seed);
        let uniform = generate(total, t_max, 31 + seed);
        let su = fit(&uniform, t_max);
        let eu = stats(&eval::fk_errors(&su, &test, Method::Default));
        // The same physics stream: the first `init` samples are the uniform set's.
        let mut phys = generator(t_max, 31 + seed, 0.3);
        let mut train: Vec<DatasetSample> = (&mut phys).take(init).collect();
        let mut round_seed = 1 + 1000 * seed;
        while train.len() < total {
            let s = fit(&train, t_max);
            let count = round.min(total - train.len());
            let req = SuggestRequest {
                count,
                t_max_ms: Some(t_max),
            };
            let t0 = std::time::Instant::now();
            let r = paul_solver::suggest::suggest_with(&s, &req, round_seed, &run.opts)
                .expect("suggest");
            eprintln!(
                "  suggested {count} ({}) in {:.2} s",
                r.strategy,
                t0.elapsed().as_secs_f64()
            );
            round_seed += 1;
            for t in r.times_ms {
                train.push(phys.measure(&t));
            }
        }
        let sa = fit(&train, t_max);
        let ea = stats(&eval::fk_errors(&sa, &test, Method::Default));
        let ratio = ea.mean / eu.mean;
        // For scale only: the same held-out times on noise-free physics (no
        // flow noise, no sphere noise), i.e. the models' own error.
        let truth = noise_free_truth(&test, t_max);
        let (tu, ta) = (
            stats(&eval::fk_errors(&su, &truth, Method::Default)),
            stats(&eval::fk_errors(&sa, &truth, Method::Default)),
        );
        println!(
            "  seed {seed}: FK default on 300 uniform held-out: uniform {:.2} mm (median {:.2}), \
             adaptive {:.2} mm (median {:.2}), ratio {ratio:.3}; against noise-free truth: \
             uniform {:.2} mm, adaptive {:.2} mm, ratio {:.3}",
            eu.mean,
            eu.median,
            ea.mean,
            ea.median,
            tu.mean,
            ta.mean,
            ta.mean / tu.mean
        );
        ratios.push(ratio);
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    println!(
        "  adaptive/uniform ratio: mean {mean:.3} over {} seeds {:?}",
        ratios.len(),
        ratios
            .iter()
            .map(|r| (r * 1000.0).round() / 1000.0)
            .collect::<Vec<_>>()
    );
}
