//! Solver latency: FK and IK in-process at 1 146 and 100 000 samples, the
//! KD-tree look-up against a brute-force linear scan (what the paper's MATLAB
//! did) in the same run, the `default` model's fit time, memory and query
//! time, and the zenoh query round trip on loopback. The last line holds the
//! figures and the ratios.
//!
//! `cargo bench -p paul-solver --bench solver`
//!
//! The 1 146-sample table comes from the simulated physics (the generator);
//! the 100 000-sample one draws its times by the paper's rules and takes its
//! poses from the 1 146-sample model (running the physics 100 000 times
//! would make the bench slow; latency does not depend on where poses came from).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::hint::black_box;
use std::time::{Duration, Instant};

use paul_common::msg::{DatasetSample, FkReply, FkRequest, IkRequest, Method};
use paul_sim::generator::{Generator, GeneratorConfig};
use paul_solver::table::{linear_nearest_times, Times};
use paul_solver::{paper, Solver, SolverConfig, Table};
use rand::SeedableRng;

fn time_per<F: FnMut(usize)>(n: usize, mut f: F) -> Duration {
    let t0 = Instant::now();
    for i in 0..n {
        f(i);
    }
    t0.elapsed() / n as u32
}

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
        paul_sim::physics::Arm::new(&paul_common::config::SimParams::default(), 3).expect("arm");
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
        .map(|s| paul_solver::eval::times_of(s).expect("times"))
        .collect();
    let targets: Vec<[f64; 3]> = test.iter().map(|s| s.position_mm).collect();
    let (small, fit_small) = solver(train);
    let r1 = measure("1146 samples", &small, fit_small, &probes, &targets);

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let big: Vec<DatasetSample> = (0..100_000u64)
        .map(|i| {
            let t = paul_solver::suggest::draw(&mut rng, 1000.0);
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

    let (p50, p99) = round_trip(&small);
    println!(
        "RESULT fk_default_1146={:.2}us ik_default_1146={:.3}ms fk_paper_1146={:.2}us fk_scan_1146={:.1}us \
         fk_paper_100k={:.2}us fk_scan_100k={:.0}us paper_vs_scan_100k={:.0}x fk_default_100k={:.1}us \
         ik_default_100k={:.2}ms ik_paper_100k={:.1}us fit_100k={:.1}s model_100k={:.1}MB fit_1146={:.1}s \
         zenoh_rtt_p50={:.0}us p99={:.0}us",
        r1.fk_default,
        r1.ik_default / 1e3,
        r1.fk_paper,
        r1.fk_scan,
        r2.fk_paper,
        r2.fk_scan,
        r2.fk_scan / r2.fk_paper,
        r2.fk_default,
        r2.ik_default / 1e3,
        r2.ik_paper,
        r2.fit_s,
        r2.mem_mb,
        r1.fit_s,
        p50,
        p99
    );
    let _ = (r1.ik_paper, r1.mem_mb);
}

/// FK query round trips between two zenoh sessions on loopback: p50, p99 (µs).
fn round_trip(s: &Solver) -> (f64, f64) {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .map(|a| a.port())
            .expect("port");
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
        let server = zenoh::open(conf(true)).await.expect("server session");
        let client = zenoh::open(conf(false)).await.expect("client session");
        let q = server
            .declare_queryable("bench/solver/fk")
            .await
            .expect("queryable");
        let key = "bench/solver/fk";
        let req = FkRequest {
            times_ms: vec![200.0, 0.0, 500.0, 0.0, 300.0, 100.0, 700.0, 0.0, 50.0],
            method: Some(Method::Default),
        };
        let mut rtts = Vec::new();
        for i in 0..2200 {
            let t0 = Instant::now();
            let get =
                paul_common::query::query::<FkReply>(&client, key, &req, Duration::from_secs(5));
            let serve = async {
                if let Ok(query) = q.recv_async().await {
                    let r: Result<FkRequest, _> = paul_common::query::parse_request(&query);
                    let reply = r.and_then(|r| s.fk(&r));
                    paul_common::query::reply(&query, reply).await;
                }
            };
            let (got, ()) = tokio::join!(get, serve);
            if got.is_ok() && i >= 200 {
                rtts.push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
        rtts.sort_by(f64::total_cmp);
        let pct = |p: f64| {
            rtts.get(((rtts.len() as f64 - 1.0) * p) as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        (pct(0.5), pct(0.99))
    })
}
