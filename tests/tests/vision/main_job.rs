//! The README's main job (`scripts/run-sim.sh`), short: the simulated rig up,
//! `ik-plane` open and closed loop through the cameras on two points, a short
//! path, the rig stopped. What it prints is checked against the simulated
//! truth it recorded: every measured landing against the truth at its stamp,
//! the printed means against the moves' reports.

use std::collections::BTreeMap;
use std::process::Command;
use std::time::Duration;

use paul_common::geometry::distance_mm;
use paul_common::msg::{MoveEnd, MoveReport, SimTruth, Vec3};
use paul_integration::*;

/// The truth nearest `stamp_ns` (the truth is published every few ms).
fn truth_at(truth: &BTreeMap<u64, Vec3>, stamp_ns: u64) -> Vec3 {
    let after = truth.range(stamp_ns..).next();
    let before = truth.range(..stamp_ns).next_back();
    let pick = match (before, after) {
        (Some(b), Some(a)) => {
            if stamp_ns - b.0 <= a.0 - stamp_ns {
                b
            } else {
                a
            }
        }
        (Some(x), None) | (None, Some(x)) => x,
        (None, None) => panic!("no truth recorded"),
    };
    assert!(
        pick.0.abs_diff(stamp_ns) < 50_000_000,
        "no truth within 50 ms of {stamp_ns}"
    );
    *pick.1
}

/// The number after `label` on the printed line that starts with it (after spaces).
fn printed(out: &str, label: &str, column: usize) -> f64 {
    let line = out
        .lines()
        .find(|l| l.trim_start().starts_with(label))
        .unwrap_or_else(|| panic!("no line `{label}` in:\n{out}"));
    let rest = line.trim_start()[label.len()..].split_whitespace();
    rest.clone().nth(column).unwrap().parse().unwrap()
}

#[test]
fn the_main_job_moves_the_arm_where_it_says() {
    let _turn = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let report = dir.path().join("report");
    let out = run_with_timeout(
        Command::new("bash")
            .arg(root().join("scripts/run-sim.sh"))
            .env("PAUL_BIN", bin_dir())
            .env("PAUL_CONFIG", &cfg)
            .env("PAUL_REPORT", &report)
            .env("PAUL_POINTS", "2")
            .env("PAUL_EXIT", "1"),
        Duration::from_secs(600),
    );
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let rig_log = std::fs::read_to_string(report.join("rig.log")).unwrap_or_default();
    assert!(
        out.status.success(),
        "main job failed ({}):\n{stdout}\n{stderr}\nrig log tail:\n{}",
        out.status,
        rig_log
            .lines()
            .rev()
            .take(40)
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!("{stdout}");

    // The recording of the run, read back: the truth by stamp.
    let rec = paul_common::dataset::read_raw(report.join("run.mcap")).unwrap();
    assert!(rec.truncated.is_none(), "the recording was finished");
    let truth: BTreeMap<u64, Vec3> = rec
        .messages
        .iter()
        .filter(|m| m.topic.ends_with("sim/truth"))
        .map(|m| {
            let t: SimTruth = serde_json::from_slice(&m.data).unwrap();
            (t.stamp_ns, t.position_mm)
        })
        .collect();
    assert!(truth.len() > 1000, "{} truths recorded", truth.len());

    // ik-plane: every landing the cameras measured is where the arm was.
    let moves: Vec<(String, MoveReport)> =
        serde_json::from_str(&std::fs::read_to_string(report.join("ik-plane/moves.json")).unwrap())
            .unwrap();
    assert_eq!(moves.len(), 2, "two plane points");
    let (mut open_truth, mut closed_truth, mut closed_printed) = (vec![], vec![], vec![]);
    for (_, m) in &moves {
        for s in &m.steps {
            let t = truth_at(&truth, s.stamp_ns);
            let d = distance_mm(s.reached.position_mm, t);
            assert!(
                d <= 1.5,
                "measured {:?}, truth {t:?}: {d:.2} mm apart",
                s.reached.position_mm
            );
        }
        // max_steps 4 corrections, then at most 4 steps back to the best
        // one's times (paul-motion's BACK_TRIES).
        assert!(
            m.corrections() <= 4 && m.steps_back() <= 4,
            "{} corrections, {} steps back: {m:?}",
            m.corrections(),
            m.steps_back()
        );
        if let Some(first) = m.steps.first() {
            open_truth.push(distance_mm(
                truth_at(&truth, first.stamp_ns),
                m.target.position_mm,
            ));
        }
        // A move the cameras lost the beacon in stopped, saying so; the
        // closed-loop row is over the others.
        if let MoveEnd::Stopped(why) = &m.end {
            assert!(why.contains("pose"), "{why}");
            continue;
        }
        let last = m.steps.last().unwrap();
        closed_truth.push(distance_mm(
            truth_at(&truth, last.stamp_ns),
            m.target.position_mm,
        ));
        closed_printed.push(last.error_mm);
    }
    assert!(!closed_truth.is_empty(), "no move finished: {moves:?}");
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let shown = printed(&stdout, "parallel closed loop", 1);
    assert!(
        (shown - mean(&closed_printed)).abs() < 0.006,
        "printed closed-loop mean {shown} mm, moves.json says {:.3}",
        mean(&closed_printed)
    );
    println!(
        "by the truth: open loop {:.2} mm, closed loop {:.2} mm (printed {shown:.2})",
        mean(&open_truth),
        mean(&closed_truth)
    );
    assert!(
        mean(&closed_truth) <= 3.5,
        "closed loop lands within a few mm: {closed_truth:?}"
    );

    // The path: three points, each landing where the cameras said.
    let path: Vec<MoveReport> =
        serde_json::from_str(&std::fs::read_to_string(report.join("path.json")).unwrap()).unwrap();
    assert_eq!(path.len(), 3, "{stdout}");
    for m in &path {
        let s = m.last().unwrap();
        let d = distance_mm(s.reached.position_mm, truth_at(&truth, s.stamp_ns));
        assert!(
            d <= 1.5,
            "path point {:?}: measured vs truth {d:.2} mm",
            m.target
        );
    }
    assert!(stdout.contains("path: 3 of 3 points reached"), "{stdout}");
    assert!(stdout.contains("report:"), "{stdout}");
}
