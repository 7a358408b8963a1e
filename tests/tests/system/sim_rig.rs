//! The simulated rig as a process: `paul-sim` keeps its bench symlink,
//! publishes `<ns>/sim/truth` at 100 Hz or more, and takes fault injection
//! over zenoh (`paulctl sim`), refusing a channel that does not exist.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

fn paulctl(cfg: &std::path::Path, args: &[&str]) -> std::process::Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        Duration::from_secs(20),
    )
}

#[test]
fn sim_publishes_truth_and_takes_faults() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let sim = Command::new(bin("paul-sim"))
        .arg("--config")
        .arg(&cfg)
        .args(["--payload-g", "55"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _sim = Guard(sim);
    let link = dir.path().join("bench");
    let t0 = Instant::now();
    while !link.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(15),
            "no bench link at {link:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let target = std::fs::read_link(&link).unwrap();
    assert!(target.starts_with("/dev/pts/"), "{target:?}");

    // Rate: truth samples seen by a subscriber over two seconds; the period
    // is judged by the median gap between the samples' own stamps, so a
    // moment of load on the test machine does not decide it.
    let common = paul_common::RigConfig::load(&cfg).unwrap();
    let rt = tokio_rt();
    let (count, gaps, first, last) = rt.block_on(async {
        let session = paul_common::session::open(
            &common,
            paul_common::session::Participant::Tool,
            &Default::default(),
        )
        .await
        .unwrap();
        let keys = paul_common::Keys::new("paul");
        let sub = session.declare_subscriber(keys.sim_truth()).await.unwrap();
        // Wait for the first sample (connection set-up), then count.
        let first = tokio::time::timeout(Duration::from_secs(15), sub.recv_async())
            .await
            .expect("truth within 15 s")
            .unwrap();
        let first: paul_common::msg::SimTruth =
            serde_json::from_slice(&first.payload().to_bytes()).unwrap();
        let start = Instant::now();
        let mut n = 0u32;
        let mut gaps = Vec::new();
        let mut last = first.clone();
        while start.elapsed() < Duration::from_secs(2) {
            if let Ok(Ok(s)) =
                tokio::time::timeout(Duration::from_millis(200), sub.recv_async()).await
            {
                let truth: paul_common::msg::SimTruth =
                    serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                gaps.push(truth.stamp_ns.saturating_sub(last.stamp_ns) as f64 * 1e-6);
                last = truth;
                n += 1;
            }
        }
        let _ = session.close().await;
        (n, gaps, first, last)
    });
    let mut gaps = gaps;
    gaps.sort_by(f64::total_cmp);
    let median = gaps[gaps.len() / 2];
    let rate = count as f64 / 2.0;
    println!("truth: {rate:.0} samples/s received, median period {median:.2} ms");
    assert!(
        median <= 10.0,
        "truth slower than 100 Hz: median period {median} ms"
    );
    assert!(
        last.sim_time_s > first.sim_time_s + 1.5,
        "sim time advances"
    );
    assert!(last.stamp_ns > first.stamp_ns);
    assert_eq!(last.payload_g, 55.0);
    assert_eq!(last.fills_ms.len(), 9);
    let length = -last.position_mm[2];
    assert!((380.0..=400.0).contains(&length), "hanging length {length}");

    // Fault injection over zenoh, as a person does with paulctl.
    let out = paulctl(&cfg, &["sim", "puncture", "4"]);
    assert!(out.status.success(), "{out:?}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["punctured"], serde_json::json!([4]));
    let out = paulctl(&cfg, &["sim", "occlude", "cam1", "blue"]);
    assert!(out.status.success(), "{out:?}");
    let out = paulctl(&cfg, &["sim", "truth"]);
    let truth: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(truth["punctured"], serde_json::json!([4]));
    assert_eq!(truth["occluded"][0]["camera"], "cam1");

    let out = paulctl(&cfg, &["sim", "puncture", "9"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("channel 9 does not exist"), "{err}");
}

#[test]
fn sim_refuses_out_of_range_parameters() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let out = run_with_timeout(
        Command::new(bin("paul-sim"))
            .arg("--config")
            .arg(&cfg)
            .args(["--payload-g", "5000"]),
        Duration::from_secs(20),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("sim.payload_g"));
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("[sim]\n", "[sim]\nwobble = 3\n");
    std::fs::write(&cfg, text).unwrap();
    let out = run_with_timeout(
        Command::new(bin("paul-sim")).arg("--config").arg(&cfg),
        Duration::from_secs(20),
    );
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("wobble"));
}

fn tokio_rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}
