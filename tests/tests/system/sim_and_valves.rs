//! The simulated rig end to end, as a person at the rig drives it: `paul-sim`
//! and `paul-valves` as separate processes over the sim's pseudo-terminal,
//! `paulctl valves` commands over zenoh, `paulctl sim truth` to see the arm.
//! Run once at real time and once with the rig file at 10× real time.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

fn paulctl(cfg: &Path, args: &[&str]) -> std::process::Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        Duration::from_secs(30),
    )
}

fn json(out: &std::process::Output) -> serde_json::Value {
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {out:?}"))
}

/// `paulctl sim truth`: one ground-truth sample.
fn truth(cfg: &Path) -> serde_json::Value {
    json(&paulctl(cfg, &["sim", "truth"]))
}

fn sim_time_s(truth: &serde_json::Value) -> f64 {
    truth["sim_time_s"]
        .as_f64()
        .unwrap_or_else(|| panic!("no sim_time_s: {truth}"))
}

/// The first `paulctl sim truth` that satisfies `pred`, looking every
/// 100 ms (each look is a `paulctl` run: a tighter loop would load the
/// machine the sim runs on) for up to 30 s of real time.
fn truth_when(cfg: &Path, pred: impl Fn(&serde_json::Value) -> bool) -> Option<serde_json::Value> {
    wait_for(Duration::from_secs(30), Duration::from_millis(100), || {
        Some(truth(cfg)).filter(&pred)
    })
}

fn start(cfg: &Path, service: &str, log: &Path) -> Guard {
    let log = std::fs::File::create(log).unwrap();
    Guard(
        Command::new(bin(&format!("paul-{service}")))
            .arg("--config")
            .arg(cfg)
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    )
}

fn drive_the_arm(time_scale: f64) {
    let dir = tempfile::tempdir().unwrap();
    let cfg = scaled_config(dir.path(), time_scale);
    let _sim = start(&cfg, "sim", &dir.path().join("sim.log"));
    let _valves = start(&cfg, "valves", &dir.path().join("valves.log"));

    // The gateway finds the bench by itself. (A machine loaded enough to
    // starve the gateway for the whole heartbeat timeout while it starts
    // makes the bench latch, as it should; a person would re-arm, so do we.)
    let t0 = Instant::now();
    loop {
        let out = paulctl(&cfg, &["valves", "state", "--json"]);
        if out.status.success() {
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            if v["connected"] == true && v["latched_fault"].is_null() {
                break;
            }
            if v["connected"] == true {
                println!(
                    "bench latched at start-up ({}): re-arming",
                    v["latched_fault"]
                );
                paulctl(&cfg, &["valves", "rearm"]);
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "gateway never connected:\n{}",
            std::fs::read_to_string(dir.path().join("valves.log")).unwrap()
        );
        std::thread::sleep(Duration::from_millis(200));
    }

    let rest = truth(&cfg);
    let v = json(&paulctl(&cfg, &["valves", "inflate", "0", "600", "--json"]));
    assert_eq!(v["ok"], true, "{v}");
    let fill = v["state"]["channels"][0]["fill_ms"].as_f64().unwrap();
    assert!((fill - 600.0).abs() < 1.0, "gateway's fill estimate {fill}");

    let logs = || {
        format!(
            "sim:\n{}\nvalves:\n{}",
            std::fs::read_to_string(dir.path().join("sim.log")).unwrap_or_default(),
            std::fs::read_to_string(dir.path().join("valves.log")).unwrap_or_default()
        )
    };

    // Let the swing die down (2 s of simulated time), then look at the arm.
    let settled_at = sim_time_s(&truth(&cfg)) + 2.0;
    let bent = truth_when(&cfg, |t| sim_time_s(t) >= settled_at).unwrap_or_else(|| {
        panic!(
            "the sim's clock never reached {settled_at:.2} s (2 s after the inflation):\n{}",
            logs()
        )
    });
    let fills: Vec<f64> = serde_json::from_value(bent["fills_ms"].clone()).unwrap();
    assert!(
        fills[0] > 400.0 && fills[0] < 620.0,
        "bladder 0 holds air: {fills:?}\n{bent}\n{}",
        logs()
    );
    assert!(
        fills[1..].iter().all(|f| *f < 1.0),
        "only bladder 0: {fills:?}"
    );
    let moved = paul_common::geometry::distance_mm(
        serde_json::from_value(rest["position_mm"].clone()).unwrap(),
        serde_json::from_value(bent["position_mm"].clone()).unwrap(),
    );
    println!(
        "time scale {time_scale}: bladder 0 at {:.0} ms-eq, tip moved {moved:.1} mm",
        fills[0]
    );
    assert!(moved > 20.0, "the tip moved {moved} mm");

    // A third bladder in segment 0 is refused, and nothing moves.
    json(&paulctl(&cfg, &["valves", "inflate", "1", "100", "--json"]));
    let refused = paulctl(&cfg, &["valves", "inflate", "2", "100"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains("channel"), "{err}");
    let after = truth(&cfg);
    let fills: Vec<f64> = serde_json::from_value(after["fills_ms"].clone()).unwrap();
    assert!(fills[2] < 1.0, "no air into bladder 2: {fills:?}");

    // Back to zero under the policy: exhaust takes the deflation factor.
    let v = json(&paulctl(
        &cfg,
        &[
            "valves", "set", "0", "0", "0", "0", "0", "0", "0", "0", "0", "--json",
        ],
    ));
    assert_eq!(v["ok"], true, "{v}");
    // Empty within 0.5 s of simulated time, plus 0.2 s of real time for slack.
    let vent_by = sim_time_s(&truth(&cfg)) + 0.5 + 0.2 * time_scale;
    let empty = truth_when(&cfg, |t| {
        let fills: Vec<f64> = serde_json::from_value(t["fills_ms"].clone()).unwrap();
        fills.iter().all(|f| *f < 30.0) || sim_time_s(t) >= vent_by
    })
    .unwrap_or_else(|| {
        panic!(
            "neither vented nor the sim's clock at {vent_by:.2} s:\n{}",
            logs()
        )
    });
    let fills: Vec<f64> = serde_json::from_value(empty["fills_ms"].clone()).unwrap();
    assert!(fills.iter().all(|f| *f < 30.0), "vented back: {fills:?}");

    // E-stop from the command line latches the bench until re-armed.
    let out = paulctl(&cfg, &["valves", "estop"]);
    assert!(out.status.success(), "{out:?}");
    let t0 = Instant::now();
    loop {
        let v = json(&paulctl(&cfg, &["valves", "state", "--json"]));
        if !v["latched_fault"].is_null() {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(5),
            "e-stop did not latch: {v}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    let refused = paulctl(&cfg, &["valves", "inflate", "4", "100"]);
    assert!(
        !refused.status.success(),
        "inflating while latched is refused"
    );
    json(&paulctl(&cfg, &["valves", "rearm", "--json"]));
    json(&paulctl(&cfg, &["valves", "inflate", "4", "100", "--json"]));
}

/// One after the other, not in parallel: at 10× the bench's heartbeat
/// timeout is 100 ms of real time, and two rigs at once on a 2-core machine
/// are more load than the test is about.
#[test]
fn a_person_drives_the_simulated_arm_at_1x_then_10x() {
    drive_the_arm(1.0);
    drive_the_arm(10.0);
}
