//! The solver's accuracy figures on generated datasets (the direct generator,
//! the same path as `paulctl dataset generate`, 0.3 mm sphere noise): FK and
//! IK, `paper` and `default`, both on the same data in the same run; IK
//! answers executed on the simulated physics in-process (noise-free, from
//! zero, as the dataset's samples were) and the reached tip measured.
//!
//! `cargo run --release -p paul-kinematics --example figures [-- quick]`, or only
//! the adaptive-sampling comparison: `... --example figures -- adaptive [seeds=0,1,2]`
//! (options: see [`AdaptiveRun`]), or the error floor of the adaptive
//! comparison's held-out set: `... -- floor [sizes=1200,2400,4800,9600]
//! [repeats=6] [seed=0]` (see [`floor`]), or where the 1 200-uniform model
//! errs: `... -- diag` (see [`diag`]).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use paul_common::config::SimParams;
use paul_common::msg::{DatasetSample, Method, SuggestRequest};
use paul_kinematics::eval::{self, stats};
use paul_kinematics::suggest::SuggestOptions;
use paul_kinematics::{Solver, SolverConfig, Table};
use paul_twin::generator::{Generator, GeneratorConfig};
use paul_twin::physics::Arm;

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
        "  fitted {} samples in {:.1} s (valve rise {:.1} ms)",
        train.len(),
        t0.elapsed().as_secs_f64(),
        s.model().map_or(0.0, |m| m.params().rise * t_max_ms)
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
    if std::env::args().any(|a| a == "diag") {
        diag();
        return;
    }
    if std::env::args().any(|a| a == "floor") {
        floor();
        return;
    }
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
    // The measured held-out poses carry the rig's repeatability (about
    // 1.4 mm); against the noise-free physics the model's own error shows.
    let truth = noise_free_truth(&test, 1000.0);
    let mut rows = Vec::new();
    for mult in [1usize, 2, 4, 10] {
        let n = 1146 * mult;
        println!("-- {n} training samples ({mult}x)");
        let train = generate(n, 1000.0, 1000 + mult as u64);
        let s = fit(&train, 1000.0);
        let own = stats(&eval::fk_errors(&s, &truth, Method::Default)).mean;
        rows.push((n, figures(&s, &test, 1000.0), own));
    }
    println!(
        "samples | FK paper | FK default | IK paper | IK default  (mean mm) | FK default vs noise-free"
    );
    for (n, f, own) in &rows {
        println!(
            "{n:7} | {:8.2} | {:10.2} | {:8.2} | {:10.2}             | {own:6.2}",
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
/// [round=150] [total=1200] [pool=10] [poolmin=64]`.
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
                "pool" => r.opts.pool_per_pick = f() as usize,
                "poolmin" => r.opts.pool_min = f() as usize,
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
            let r = paul_kinematics::suggest::suggest_with(&s, &req, round_seed, &run.opts)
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
        // The paper's look-up on the same two tables, for comparison.
        let (pu, pa) = (
            stats(&eval::fk_errors(&su, &test, Method::Paper)),
            stats(&eval::fk_errors(&sa, &test, Method::Paper)),
        );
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
             uniform {:.2} mm, adaptive {:.2} mm, ratio {:.3}; FK paper: uniform {:.2} mm, \
             adaptive {:.2} mm, ratio {:.3}",
            eu.mean,
            eu.median,
            ea.mean,
            ea.median,
            tu.mean,
            ta.mean,
            ta.mean / tu.mean,
            pu.mean,
            pa.mean,
            pa.mean / pu.mean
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

/// Mean and root mean square of `e`.
fn mean_rms(e: &[f64]) -> (f64, f64) {
    let n = e.len().max(1) as f64;
    (
        e.iter().sum::<f64>() / n,
        (e.iter().map(|v| v * v).sum::<f64>() / n).sqrt(),
    )
}

/// The floor of the adaptive comparison (its held-out set of seed `seed`:
/// 300 uniform samples): (a) the FK `default` error with more and more
/// uniform samples (the adaptive comparison's uniform stream, extended),
/// against the measured held-out poses and against the noise-free physics;
/// and trained on the same times run on the noise-free physics (what the
/// training noise costs); (b) repeatability: the held-out time vectors run `repeats` times more, each
/// after 1 to 3 random samples (fresh sphere noise, flow noise and history),
/// the mean distance of a run from the per-vector mean of the runs (and
/// that scaled by √(R/(R−1)), the distance from the true mean), and of the
/// held-out measurement itself from the runs' mean.
fn floor() {
    use rand::{Rng, SeedableRng};
    let t_max = 1000.0;
    let mut sizes = vec![1200usize, 2400, 4800, 9600];
    let (mut repeats, mut seed) = (6usize, 0u64);
    for a in std::env::args().skip(1) {
        let Some((k, v)) = a.split_once('=') else {
            continue;
        };
        match k {
            "sizes" => sizes = v.split(',').map(|s| s.parse().expect("size")).collect(),
            "repeats" => repeats = v.parse().expect("repeats"),
            "seed" => seed = v.parse().expect("seed"),
            _ => panic!("unknown option {k}"),
        }
    }
    println!("== floor: the adaptive comparison's 300 held-out samples (seed {seed})");
    let test = generate(300, t_max, 4242 + seed);
    let truth = noise_free_truth(&test, t_max);
    // (b) repeatability
    let r = repeats.max(2);
    let mut runs: Vec<Vec<[f64; 3]>> = vec![Vec::new(); test.len()];
    for k in 0..r {
        let mut g = generator(t_max, 7000 + k as u64, 0.3);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8000 + k as u64);
        for (i, s) in test.iter().enumerate() {
            for _ in 0..rng.gen_range(1..=3) {
                let t = g.draw_times();
                g.measure(&t);
            }
            runs[i].push(g.measure(&eval::times_of(s).expect("times")).position_mm);
        }
    }
    let d = paul_common::geometry::distance_mm;
    let mean_of = |v: &[[f64; 3]]| -> [f64; 3] {
        let n = v.len() as f64;
        std::array::from_fn(|c| v.iter().map(|p| p[c]).sum::<f64>() / n)
    };
    let mut spread = Vec::new();
    let (mut held, mut bias) = (Vec::new(), Vec::new());
    for (i, v) in runs.iter().enumerate() {
        let m = mean_of(v);
        spread.extend(v.iter().map(|p| d(*p, m)));
        held.push(d(test[i].position_mm, m));
        bias.push(d(truth[i].position_mm, m));
    }
    let (sm, sr) = mean_rms(&spread);
    let f = (r as f64 / (r as f64 - 1.0)).sqrt();
    let (hm, hr) = mean_rms(&held);
    let (bm, br) = mean_rms(&bias);
    println!(
        "  repeatability ({r} runs a vector): a run from the runs' mean: mean {sm:.3} mm, rms {sr:.3}; \
         x√(R/(R−1)) (from the true mean): mean {:.3}, rms {:.3}",
        sm * f,
        sr * f
    );
    println!(
        "  the held-out measurement from the runs' mean: mean {hm:.3} mm, rms {hr:.3}; \
         the noise-free pose from the runs' mean: mean {bm:.3} mm, rms {br:.3}"
    );
    // (a) data scaling
    let all = generate(*sizes.iter().max().expect("a size"), t_max, 31 + seed);
    println!(
        "samples | vs measured: mean  rms | vs noise-free: mean  rms | trained noise-free, vs noise-free: mean  (FK default, mm)"
    );
    let mut rows = Vec::new();
    for &n in &sizes {
        let s = fit(&all[..n], t_max);
        let (mm, mr) = mean_rms(&eval::fk_errors(&s, &test, Method::Default));
        let (tm, tr) = mean_rms(&eval::fk_errors(&s, &truth, Method::Default));
        let clean = fit(&noise_free_truth(&all[..n], t_max), t_max);
        let (cm, _) = mean_rms(&eval::fk_errors(&clean, &truth, Method::Default));
        println!("{n:7} | {mm:17.3} {mr:5.3} | {tm:19.3} {tr:5.3} | {cm:38.3}");
        rows.push((n, mm, mr, tm, tr));
    }
    let (_, m0, r0, _, _) = rows[0];
    for (n, mm, mr, tm, tr) in &rows {
        println!(
            "  {n}: vs measured {:.3}x (rms {:.3}x) the {} uniform; noise-free mean {tm:.3} rms {tr:.3}",
            mm / m0,
            mr / r0,
            rows[0].0
        );
    }
}

/// Where the 1 200-uniform model errs (against the noise-free physics), by
/// features of the held-out time vectors, quartile bins.
fn diag() {
    let t_max = 1000.0;
    let test = generate(300, t_max, 4242);
    let truth = noise_free_truth(&test, t_max);
    let train = generate(1200, t_max, 31);
    let s = fit(&train, t_max);
    let e = eval::fk_errors(&s, &truth, Method::Default);
    let gp = s.model().unwrap();
    let xs: Vec<_> = train
        .iter()
        .map(|t| gp.scaled(&eval::times_of(t).unwrap()))
        .collect();
    let feats: Vec<(&str, Vec<f64>)> = vec![
        (
            "sum t",
            test.iter()
                .map(|t| eval::times_of(t).unwrap().iter().sum())
                .collect(),
        ),
        (
            "max t",
            test.iter()
                .map(|t| {
                    eval::times_of(t)
                        .unwrap()
                        .iter()
                        .cloned()
                        .fold(0.0, f64::max)
                })
                .collect(),
        ),
        (
            "min t>0",
            test.iter()
                .map(|t| {
                    eval::times_of(t)
                        .unwrap()
                        .iter()
                        .cloned()
                        .filter(|v| *v > 0.0)
                        .fold(1e9, f64::min)
                })
                .collect(),
        ),
        (
            "seg1 sum",
            test.iter()
                .map(|t| eval::times_of(t).unwrap()[..3].iter().sum())
                .collect(),
        ),
        (
            "seg3 sum",
            test.iter()
                .map(|t| eval::times_of(t).unwrap()[6..].iter().sum())
                .collect(),
        ),
        (
            "nn dist",
            test.iter()
                .map(|t| {
                    let u = gp.scaled(&eval::times_of(t).unwrap());
                    xs.iter()
                        .map(|x| (0..9).map(|d| (x[d] - u[d]).powi(2)).sum::<f64>())
                        .fold(1e9, f64::min)
                        .sqrt()
                })
                .collect(),
        ),
        (
            "tip radius",
            truth
                .iter()
                .map(|t| (t.position_mm[0].powi(2) + t.position_mm[1].powi(2)).sqrt())
                .collect(),
        ),
    ];
    println!("length scales {:?}", gp.params());
    for (name, f) in feats {
        let mut idx: Vec<usize> = (0..f.len()).collect();
        idx.sort_by(|a, b| f[*a].total_cmp(&f[*b]));
        let q = idx.len() / 4;
        let bins: Vec<String> = (0..4)
            .map(|b| {
                let part = &idx[b * q..if b == 3 { idx.len() } else { (b + 1) * q }];
                let m = part.iter().map(|&i| e[i]).sum::<f64>() / part.len() as f64;
                format!(
                    "[{:.0}..{:.0}] {m:.2}",
                    f[part[0]],
                    f[*part.last().unwrap()]
                )
            })
            .collect();
        println!("  {name:10}: {}", bins.join(" | "));
    }
    let mut es = e.clone();
    es.sort_by(f64::total_cmp);
    let top: f64 = es[es.len() * 9 / 10..].iter().sum::<f64>() / es.iter().sum::<f64>();
    println!("  mean {:.2}, median {:.2}, p90 {:.2}, max {:.2}, share of the total from the worst 10%: {top:.2}", es.iter().sum::<f64>() / es.len() as f64, es[es.len()/2], es[es.len()*9/10], es[es.len()-1]);
}
