//! Solver latency: FK and IK in-process at 1 146 and 100 000 samples, the
//! paper's look-up (through the table's [`paper::TimesIndex`], KD-trees per
//! zero pattern) against a brute-force
//! linear scan (what the paper's MATLAB did) in the same run, the `default`
//! model's fit time, memory and query time, and the zenoh query round trip
//! on loopback to the solver service (started in-process). Every latency is
//! the best of several passes. The last line holds the figures, the ratios
//! and whether each target is met.
//!
//! `cargo bench -p paul-solver --bench solver [-- --small-only]`
//!
//! The 1 146-sample table comes from the simulated physics (the generator);
//! the 100 000-sample one draws its times by the paper's rules and takes its
//! poses from the 1 146-sample model (running the physics 100 000 times
//! would make the bench slow; latency does not depend on where poses came from).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::hint::black_box;
use std::time::{Duration, Instant};

use paul_common::msg::{DatasetSample, FkReply, FkRequest, IkRequest, Method};
use paul_kinematics::table::{linear_nearest_times, Times};
use paul_kinematics::{paper, Solver, SolverConfig, Table};
use paul_twin::generator::{Generator, GeneratorConfig};
use rand::SeedableRng;

/// Time per call of `f(0..n)`: the best of [`BATCHES`] passes (the machine
/// may be shared: the quickest pass is the least disturbed one).
fn time_per<F: FnMut(usize)>(n: usize, mut f: F) -> Duration {
    (0..BATCHES)
        .map(|_| {
            let t0 = Instant::now();
            for i in 0..n {
                f(i);
            }
            t0.elapsed() / n as u32
        })
        .min()
        .unwrap_or_default()
}

/// Passes over the probes per figure.
const BATCHES: usize = 7;

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn solver(samples: &[DatasetSample]) -> (Solver, f64) {
    let table = Table::from_samples(None, samples).expect("table");
    let mut s = Solver::new(SolverConfig::new(1000.0), table);
    let t0 = Instant::now();
    s.fit().expect("fit");
    (s, t0.elapsed().as_secs_f64())
}

fn ik_req(p: [f64; 3], m: Method) -> IkRequest {
    IkRequest {
        position_mm: p,
        quaternion_wxyz: None,
        euler_zyx_deg: None,
        current_times_ms: None,
        method: Some(m),
        mm_per_deg: None,
    }
}

struct Row {
    fk_paper: f64,
    fk_scan: f64,
    fk_default: f64,
    ik_paper: f64,
    ik_default: f64,
    fit_s: f64,
    mem_mb: f64,
}

fn measure(name: &str, s: &Solver, fit_s: f64, probes: &[Times], targets: &[[f64; 3]]) -> Row {
    let n = probes.len();
    let t = s.table();
    let fk_paper = us(time_per(n, |i| {
        black_box(paper::fk(t, &probes[i]));
    }));
    let scan_n = if t.len() > 10_000 { 200 } else { n };
    let fk_scan = us(time_per(scan_n, |i| {
        let nn = linear_nearest_times(t.entries(), &probes[i], paper::K);
        black_box(paper::blend_poses(t, &nn));
    }));
    let fk_default = us(time_per(n, |i| {
        black_box(s.predict(&probes[i], Method::Default));
    }));
    let m = targets.len();
    let ik_paper = us(time_per(m, |i| {
        black_box(s.ik(&ik_req(targets[i], Method::Paper)).ok());
    }));
    let ik_default = us(time_per(m, |i| {
        black_box(s.ik(&ik_req(targets[i], Method::Default)).ok());
    }));
    let mem_mb = s.model().map_or(0.0, |g| g.memory_bytes() as f64 / 1e6);
    println!(
        "{name}: FK paper {fk_paper:.2} us (scan {fk_scan:.1} us, {:.0}x), FK default {fk_default:.2} us, \
         IK paper {ik_paper:.1} us, IK default {:.3} ms, default fit {fit_s:.2} s, model {mem_mb:.1} MB",
        fk_scan / fk_paper,
        ik_default / 1e3
    );
    Row {
        fk_paper,
        fk_scan,
        fk_default,
        ik_paper,
        ik_default,
        fit_s,
        mem_mb,
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        return; // `cargo test --benches` probes with --list
    }
    let arm =
        paul_twin::physics::Arm::new(&paul_common::config::SimParams::default(), 3).expect("arm");
    let gen = Generator::new(
        arm,
        GeneratorConfig {
            samples: Some(1146 + 200),
            seed: 11,
            ..GeneratorConfig::default()
        },
    );
    let all: Vec<DatasetSample> = gen.collect();
    let (train, test) = all.split_at(1146);
    let probes: Vec<Times> = test
        .iter()
        .map(|s| paul_kinematics::eval::times_of(s).expect("times"))
        .collect();
    let targets: Vec<[f64; 3]> = test.iter().map(|s| s.position_mm).collect();
    let (small, fit_small) = solver(train);
    let r1 = measure("1146 samples", &small, fit_small, &probes, &targets);
    if std::env::args().any(|a| a == "--small-only") {
        return; // profiling the 1 146-sample figures: `... --bench solver -- --small-only`
    }

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let big: Vec<DatasetSample> = (0..100_000u64)
        .map(|i| {
            let t = paul_kinematics::suggest::draw(&mut rng, 1000.0);
            let p = small.predict(&t, Method::Default).expect("model");
            let mut s = train[0].clone();
            s.index = i;
            s.times_pct = t.iter().map(|v| v / 10.0).collect();
            s.position_mm = p.position_mm;
            s.quaternion_wxyz = p.quaternion_wxyz;
            s.euler_zyx_deg = p.euler_zyx_deg;
            s
        })
        .collect();
    let (large, fit_large) = solver(&big);
    let r2 = measure("100000 samples", &large, fit_large, &probes, &targets[..50]);

    let (p50, p99) = round_trip();
    let verdict = |ok: bool| if ok { "met" } else { "MISSED" };
    let tree_x = r2.fk_scan / r2.fk_paper;
    println!(
        "RESULT 1146 samples: fk_default={:.2}us (target <=20us {}) ik_default={:.3}ms (target <=5ms {}) \
         fk_paper={:.2}us fk_scan={:.1}us ik_paper={:.1}us fit={:.1}s | \
         100000 samples: fk_scan={:.0}us, fk_paper={:.2}us ({:.0}x the scan, target >=50x {}); default fit={:.1}s model={:.1}MB fk_default={:.1}us \
         ik_default={:.2}ms ik_paper={:.1}us | zenoh fk round trip p50={:.0}us p99={:.0}us",
        r1.fk_default,
        verdict(r1.fk_default <= 20.0),
        r1.ik_default / 1e3,
        verdict(r1.ik_default <= 5000.0),
        r1.fk_paper,
        r1.fk_scan,
        r1.ik_paper,
        r1.fit_s,
        r2.fk_scan,
        r2.fk_paper,
        tree_x,
        verdict(tree_x >= 50.0),
        r2.fit_s,
        r2.mem_mb,
        r2.fk_default,
        r2.ik_default / 1e3,
        r2.ik_paper,
        p50,
        p99
    );
    let _ = r1.mem_mb;
}

/// FK query round trips on loopback to the real solver service, run
/// in-process on its own zenoh session (a free 127.0.0.1 port, multicast
/// scouting off, a namespace of its own) over the shipped dataset: p50, p99
/// (µs). Every query has a timeout and the whole section a deadline, so the
/// bench always finishes (NaN figures if the service never answered).
fn round_trip() -> (f64, f64) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut config = paul_common::RigConfig::load(&root.join("deploy/sim.toml")).expect("rig file");
    config.rig.rig.namespace = format!("bench{}", std::process::id());
    let keys = paul_common::Keys::new(config.rig.rig.namespace.clone());
    let dataset = root.join("recordings/sim-1200.mcap");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port");
    let conf = |listen: bool| {
        let mut c = zenoh::Config::default();
        let ep = format!(r#"["tcp/127.0.0.1:{port}"]"#);
        let key = if listen {
            "listen/endpoints"
        } else {
            "connect/endpoints"
        };
        c.insert_json5(key, &ep).expect("endpoint");
        c.insert_json5("scouting/multicast/enabled", "false")
            .expect("scouting");
        c
    };
    let section = async {
        let server = zenoh::open(conf(true)).await.expect("server session");
        let client = zenoh::open(conf(false)).await.expect("client session");
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let service = paul_solver::run(config, server, vec![dataset], None, async {
            let _ = stopped.await;
        });
        tokio::pin!(service);
        let key = keys.solver_fk();
        let req = FkRequest {
            times_ms: vec![200.0, 0.0, 500.0, 0.0, 300.0, 100.0, 700.0, 0.0, 50.0],
            method: Some(Method::Default),
            jacobian: false,
        };
        let ask = |timeout| paul_common::query::query::<FkReply>(&client, &key, &req, timeout);
        let measure = async {
            // Until the service is up and its first fit done.
            let ready = Instant::now();
            while ask(Duration::from_millis(500)).await.is_err() {
                if ready.elapsed() > Duration::from_secs(120) {
                    eprintln!("round trip: the solver service never answered");
                    return Vec::new();
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            let mut rtts = Vec::new();
            let mut failed = 0;
            for i in 0..2200 {
                let t0 = Instant::now();
                let got = ask(Duration::from_secs(2)).await;
                if got.is_err() {
                    failed += 1;
                } else if i >= 200 {
                    rtts.push(t0.elapsed().as_secs_f64() * 1e6);
                }
            }
            if failed > 0 {
                eprintln!("round trip: {failed} of 2200 queries failed");
            }
            rtts
        };
        let rtts = tokio::select! {
            r = measure => r,
            r = &mut service => {
                eprintln!("round trip: the solver service stopped: {r:?}");
                Vec::new()
            }
        };
        let _ = stop.send(());
        if tokio::time::timeout(Duration::from_secs(10), &mut service)
            .await
            .is_err()
        {
            eprintln!("round trip: the solver service did not stop within 10 s");
        }
        rtts
    };
    let mut rtts = rt
        .block_on(async { tokio::time::timeout(Duration::from_secs(300), section).await })
        .unwrap_or_default();
    rt.shutdown_timeout(Duration::from_secs(5));
    rtts.sort_by(f64::total_cmp);
    let pct = |p: f64| {
        rtts.get(((rtts.len() as f64 - 1.0) * p) as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    (pct(0.5), pct(0.99))
}
