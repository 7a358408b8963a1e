//! `paulctl dataset generate` writes a generated dataset MCAP that reads back
//! (here and with `paulctl dataset info`), marked as generated; bad options
//! are refused, naming them.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::Command;
use std::time::Duration;

use paul_integration::*;

#[test]
fn generate_then_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let out = dir.path().join("gen-60.mcap");
    let run = run_with_timeout(
        Command::new(bin("paulctl"))
            .args(["dataset", "generate", "-n", "60", "--seed", "3", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(120),
    );
    assert!(run.status.success(), "{run:?}");

    let ds = paul_common::dataset::read_dataset(&out).unwrap();
    assert_eq!(ds.samples.len(), 60);
    assert!(ds.report.is_complete());
    for (i, s) in ds.samples.iter().enumerate() {
        assert_eq!(s.index, i as u64);
        assert_eq!(s.source, paul_common::msg::SampleSource::Generated);
        assert_eq!(s.times_pct.len(), 9);
        for seg in s.times_pct.chunks(3) {
            assert!(seg.iter().filter(|t| **t > 0.0).count() <= 2, "{seg:?}");
            assert!(seg.iter().all(|t| (0.0..100.0).contains(t)), "{seg:?}");
        }
        assert!(
            s.position_mm[2] < -250.0,
            "the arm hangs down: {:?}",
            s.position_mm
        );
    }

    let info = run_with_timeout(
        Command::new(bin("paulctl"))
            .args(["dataset", "info", "--json", "--config"])
            .arg(&cfg)
            .arg(&out),
        Duration::from_secs(30),
    );
    assert!(info.status.success(), "{info:?}");
    let v: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
    assert_eq!(v["samples"], 60);
    assert_eq!(v["sessions"][0]["source"], "generated");
}

#[test]
fn bad_options_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let out = dir.path().join("x.mcap");
    let run = run_with_timeout(
        Command::new(bin("paulctl"))
            .args(["dataset", "generate", "--t-max-ms", "5000", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(&out),
        Duration::from_secs(30),
    );
    assert!(!run.status.success());
    assert!(
        String::from_utf8_lossy(&run.stderr).contains("--t-max-ms"),
        "{run:?}"
    );
    assert!(!out.exists(), "nothing written");
}
