//! `paulctl experiment protocols` end to end on the simulated rig
//! (`paul-sim`, `paul-valves`, `paul-recorder` at 10× real time, poses from
//! the simulated truth), at small sizes: both protocols' campaigns run by
//! the recorder, and the report folder holds the table (report.md, CSV,
//! JSON, the plot) with sane figures for both protocols.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use paul_integration::*;

/// The CSV at `path` as rows of cells, the header first.
fn csv(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The simulated rig a campaign needs, at 10× real time, in `d`: its rig
/// file, and `paul-sim`, `paul-valves`, `paul-recorder` (logs `<name>.log`).
pub(crate) fn campaign_rig(d: &Path) -> (PathBuf, [Guard; 3]) {
    let cfg = sim_config(d);
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, text.replace("time_scale = 1.0", "time_scale = 10.0")).unwrap();
    let start = |name: &str| spawn_service(&cfg, &[name], &d.join(format!("{name}.log")));
    let guards = [
        start("paul-sim"),
        start("paul-valves"),
        start("paul-recorder"),
    ];
    (cfg, guards)
}

#[test]
fn the_protocols_experiment_writes_its_table_for_both_protocols() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (cfg, _rig) = campaign_rig(d);
    let report = d.join("report");
    let mut cmd = Command::new(bin("paulctl"));
    cmd.arg("experiment")
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&report)
        .args(["--pose-source", "truth", "protocols"])
        .args(["--samples", "2", "--repeat-vectors", "2", "--repeats", "2"])
        .args(["--held-out", "2"]);
    let out = run_with_timeout(&mut cmd, Duration::from_secs(600));
    let log = |name: &str| std::fs::read_to_string(d.join(name)).unwrap_or_default();
    assert!(
        out.status.success(),
        "{out:?}\n--- recorder:\n{}\n--- valves:\n{}",
        log("paul-recorder.log"),
        log("paul-valves.log")
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(stdout.contains("protocols: ours"), "{stdout}");

    for f in [
        "report.md",
        "protocols.csv",
        "protocols.json",
        "repeatability.csv",
        "fk-errors.csv",
        "samples-over-rig-time.png",
    ] {
        let len = std::fs::metadata(report.join(f))
            .map(|m| m.len())
            .unwrap_or(0);
        assert!(len > 0, "{f} written");
    }
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    for words in [
        "samples per rig-hour",
        "repeatability",
        "What each part bought",
    ] {
        assert!(md.contains(words), "report.md says {words}:\n{md}");
    }

    let table = csv(&report.join("protocols.csv"));
    assert_eq!(
        table.len(),
        3,
        "a header and one row per protocol: {table:?}"
    );
    let col = |name: &str| table[0].iter().position(|h| h == name).unwrap();
    let num = |row: usize, name: &str| -> f64 { table[row][col(name)].parse().unwrap() };
    assert_eq!(table[1][0], "ours");
    assert_eq!(table[2][0], "paper");
    for row in [1, 2] {
        let per_sample = num(row, "rig_s_per_sample");
        assert!(
            per_sample > 1.0 && per_sample < 60.0,
            "{}: {per_sample} rig s per sample",
            table[row][0]
        );
        let per_hour = num(row, "samples_per_rig_hour");
        assert!(
            (per_hour * per_sample / 3600.0 - 1.0).abs() < 0.5,
            "{table:?}"
        );
        let spread = num(row, "spread_mean_mm");
        assert!((0.0..20.0).contains(&spread), "{table:?}");
        assert!(num(row, "fk_samples") >= 1.0, "{table:?}");
        assert!(num(row, "fk_mean_mm").is_finite(), "{table:?}");
        let parts: f64 = ["filling_s", "holding_s", "exhausting_s", "at_zero_s"]
            .iter()
            .map(|p| num(row, p))
            .sum();
        assert!(
            parts > 0.5 * per_sample && parts < 2.0 * per_sample,
            "the phases add up to about the rig time per sample: {table:?}"
        );
    }
    // the paper protocol's fixed pauses: 7 s of every sample with no fill changing
    assert!(num(2, "holding_s") + num(2, "at_zero_s") > 5.0, "{table:?}");

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("protocols.json")).unwrap())
            .unwrap();
    assert_eq!(json["figures"].as_array().unwrap().len(), 2);
    assert_eq!(json["time_scale"], 10.0);
    let runs = json["runs"].as_array().unwrap();
    assert_eq!(
        runs.len(),
        2 + 2 * 2 + 2 * 2 + 1,
        "timed, repeats, repeats with the flow noise off, held-out"
    );
    let spreads = csv(&report.join("repeatability.csv"));
    assert_eq!(spreads.len(), 1 + 2, "{spreads:?}");
    assert_eq!(
        spreads[0].len(),
        5,
        "ours, paper, and both quiet: {spreads:?}"
    );
    for cell in &spreads[1][1..] {
        let mm: f64 = cell.parse().unwrap();
        assert!((0.0..20.0).contains(&mm), "{spreads:?}");
    }
    assert_eq!(csv(&report.join("fk-errors.csv")).len(), 1 + 2);
}
