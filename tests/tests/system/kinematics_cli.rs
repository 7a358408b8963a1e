//! `paulctl fk`, `paulctl ik` and `paulctl eval` as a user runs them: in
//! process on the shipped dataset, and `eval` executing its IK answers on the
//! simulated rig through the valve gateway, the reached tip read from the
//! simulated truth.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use paul_common::msg::{EvalReport, FkReply, IkReply, Method, SolverInfo, ValveState};
use paul_integration::*;

fn paulctl<S: AsRef<std::ffi::OsStr>>(cfg: &Path, args: &[S]) -> Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        Duration::from_secs(300),
    )
}

fn parsed<T: serde::de::DeserializeOwned>(out: &Output) -> T {
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {out:?}"))
}

fn dataset() -> String {
    root()
        .join("recordings/sim-1200.mcap")
        .display()
        .to_string()
}

/// Whether `t` is one the rig policy runs: 0..t_max, at most two bladders
/// of a segment.
fn within_policy(t: &[f64], t_max: f64) -> bool {
    t.len() == 9
        && t.iter().all(|&v| (0.0..=t_max).contains(&v))
        && t.chunks(3)
            .all(|s| s.iter().filter(|&&v| v > 0.0).count() <= 2)
}

#[test]
fn fk_and_ik_in_process_on_the_shipped_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let ds = dataset();
    let times = ["200", "0", "500", "0", "300", "100", "700", "0", "50"];
    let with = |head: &[&str], tail: &[&str]| -> Vec<String> {
        head.iter()
            .chain(["--dataset", ds.as_str(), "--json"].iter())
            .chain(tail)
            .map(|s| s.to_string())
            .collect()
    };

    let fk: FkReply = parsed(&paulctl(&cfg, &with(&["fk"], &times)));
    assert_eq!(fk.method, Method::Default);
    assert!(fk.position_mm[2] < -200.0, "{fk:?}");
    let paper: FkReply = parsed(&paulctl(&cfg, &with(&["fk", "--method", "paper"], &times)));
    assert_eq!(paper.neighbours.len(), 3, "{paper:?}");

    // IK of a reachable target: that pose, inside the policy.
    let target: Vec<String> = fk.position_mm.iter().map(|v| format!("{v:.3}")).collect();
    let target: Vec<&str> = target.iter().map(String::as_str).collect();
    let ik: IkReply = parsed(&paulctl(&cfg, &with(&["ik"], &target)));
    assert!(ik.reachable, "{ik:?}");
    assert!(ik.predicted_error_mm < 10.0, "{ik:?}");
    assert!(within_policy(&ik.times_ms, 1000.0), "{ik:?}");

    // What the table and the model hold, as JSON and as text.
    let info: SolverInfo = parsed(&paulctl(&cfg, &with(&["solver"], &[])));
    assert_eq!(info.samples, 1200);
    let model = info.model.expect("a fitted model");
    assert_eq!((model.samples, model.basis), (1200, 1200), "{model:?}");
    let out = paulctl(&cfg, &["solver", "--dataset", ds.as_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{out:?}");
    assert!(
        text.contains("table: 1200 samples") && text.contains("fitted on 1200 samples (exact GP)"),
        "{text}"
    );

    // Bad input: the wrong count is a usage error; a time past t_max is
    // refused by the solver, naming the channel.
    let short = paulctl(&cfg, &with(&["fk"], &times[..8]));
    assert_eq!(short.status.code(), Some(2), "{short:?}");
    let mut long = times;
    long[4] = "5000";
    let out = paulctl(&cfg, &with(&["fk"], &long));
    assert!(!out.status.success(), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("paulctl:") && err.contains("5000"), "{err}");
}

#[test]
fn eval_runs_its_ik_answers_on_the_rig_through_the_gateway() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("time_scale = 1.0", "time_scale = 10.0");
    std::fs::write(&cfg, text).unwrap();
    let start = |service: &str| {
        let log = std::fs::File::create(dir.path().join(format!("{service}.log"))).unwrap();
        Guard(
            Command::new(bin(&format!("paul-{service}")))
                .arg("--config")
                .arg(&cfg)
                .stdout(Stdio::null())
                .stderr(log)
                .spawn()
                .unwrap(),
        )
    };
    let _sim = start("sim");
    let _valves = start("valves");
    // The IK answers run through the motion service's drive step.
    let _motion = start("motion");
    let connected = wait_until(Duration::from_secs(30), || {
        let out = paulctl(&cfg, &["valves", "state", "--json"]);
        out.status.success()
            && serde_json::from_slice::<ValveState>(&out.stdout)
                .is_ok_and(|s| s.connected && s.latched_fault.is_none())
    });
    assert!(
        connected,
        "gateway never connected:\n{}",
        std::fs::read_to_string(dir.path().join("valves.log")).unwrap()
    );

    let ds = dataset();
    let out = paulctl(
        &cfg,
        &[
            "eval",
            "--dataset",
            &ds,
            "--holdout",
            "4",
            "--pose-source",
            "truth",
            "--json",
        ],
    );
    let report: EvalReport = parsed(&out);
    assert_eq!(report.pose_source, "truth");
    assert_eq!(report.holdout, 4);
    let ik = |m: Method| {
        let e = report.methods.iter().find(|e| e.method == m).unwrap();
        let ik = e
            .ik_mm
            .unwrap_or_else(|| panic!("{m:?}: no IK answer ran on the rig: {out:?}"));
        assert_eq!(ik.count, 4, "{m:?}: every answer runs on the rig: {ik:?}");
        ik.mean
    };
    let (paper, default) = (ik(Method::Paper), ik(Method::Default));
    println!("IK executed on the rig, 4 targets: paper {paper:.2} mm, default {default:.2} mm");
    assert!(default < 10.0, "default IK reached {default:.2} mm off");
    assert!(
        default < paper,
        "default {default:.2} mm vs paper {paper:.2} mm"
    );
}
