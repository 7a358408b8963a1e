//! A camera-measured campaign when the cameras cannot see the beacon, on the
//! simulated rig as separate processes (sim, gateway, two cameras,
//! triangulator, recorder): asked while a sphere is hidden from both
//! cameras (`paulctl sim occlude`), the campaign is refused at once with a
//! reason that says what to check, and records nothing; hidden during a
//! campaign, the index is known lost within seconds, not after two 10 s
//! timeouts, is discarded after the LEDs at full brightness, the next frames
//! and one re-measurement from zero, with that reason in the recorder's
//! log; shown again, the campaign measures on and the file holds only the
//! samples measured.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use paul_common::dataset::read_dataset;
use paul_common::msg::{CampaignProgress, CampaignState};
use paul_integration::*;

fn occlude(cfg: &Path, verb: &str, cam: &str) {
    let out = paulctl(cfg, &["sim", verb, cam, "green"], Duration::from_secs(30));
    assert!(
        out.status.success(),
        "paulctl sim {verb} {cam} green: {out:?}"
    );
}

/// `paulctl campaign start … --follow --json` of `samples` samples, as a
/// child whose progress lines go to `log`.
fn campaign(cfg: &Path, file: &Path, samples: u32, log: &Path) -> Child {
    Command::new(bin("paulctl"))
        .args(["campaign", "start", "--samples", &samples.to_string()])
        .args([
            "--t-max-ms",
            "800",
            "--pose-source",
            "beacon",
            "--wait-s",
            "20",
        ])
        .args(["--follow", "--json", "--out"])
        .arg(file)
        .arg("--config")
        .arg(cfg)
        .stdout(Stdio::from(std::fs::File::create(log).unwrap()))
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn progress(log: &Path) -> Vec<CampaignProgress> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

#[test]
fn a_campaign_the_cameras_cannot_see_is_refused_or_loses_little() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    let _sim = start_service(&cfg, "sim", d);
    let _valves = start_service(&cfg, "valves", d);
    let _cameras = spawn_cameras(&cfg, d);
    let _tri = start_service(&cfg, "triangulator", d);
    let _recorder = start_service(&cfg, "recorder", d);
    let logs = || service_logs(d, &["sim", "valves", "triangulator", "recorder"]);

    // 1. Green hidden from both cameras: refused before the first index.
    let ready = wait_until(Duration::from_secs(60), || {
        paulctl(
            &cfg,
            &["sim", "occlude", "cam0", "green"],
            Duration::from_secs(10),
        )
        .status
        .success()
    });
    assert!(ready, "the sim never answered\n{}", logs());
    occlude(&cfg, "occlude", "cam1");
    let refused = d.join("refused.mcap");
    let t0 = Instant::now();
    let mut child = campaign(&cfg, &refused, 3, &d.join("refused.jsonl"));
    let status = wait_timeout(&mut child, Duration::from_secs(120)).expect("the campaign ends");
    let lines = progress(&d.join("refused.jsonl"));
    let last = lines
        .last()
        .unwrap_or_else(|| panic!("no progress\n{}", logs()));
    assert!(!status.success());
    assert_eq!(last.state, CampaignState::Failed, "{last:?}");
    let error = last.error.clone().unwrap_or_default();
    assert!(
        error.contains("the cameras see no beacon with the arm at rest") && error.contains("LEDs"),
        "{error}"
    );
    assert!(read_dataset(&refused).unwrap().samples.is_empty());
    println!(
        "FIGURES refused in {:.1} s: {error}",
        t0.elapsed().as_secs_f64()
    );

    // 2. Shown again, a campaign runs; hidden at its second index, that
    // index is discarded within seconds, and the rest is measured.
    occlude(&cfg, "reveal", "cam0");
    occlude(&cfg, "reveal", "cam1");
    let file = d.join("lossy.mcap");
    let log = d.join("lossy.jsonl");
    let mut child = campaign(&cfg, &file, 4, &log);
    let second = wait_until(Duration::from_secs(120), || {
        progress(&log).iter().any(|p| p.recorded >= 1)
    });
    assert!(second, "no sample measured\n{}", logs());
    occlude(&cfg, "occlude", "cam0");
    occlude(&cfg, "occlude", "cam1");
    let hidden = Instant::now();
    let lost = wait_until(Duration::from_secs(60), || {
        progress(&log).iter().any(|p| p.failures >= 1)
    });
    let took = hidden.elapsed();
    occlude(&cfg, "reveal", "cam0");
    occlude(&cfg, "reveal", "cam1");
    assert!(lost, "the hidden index was never discarded\n{}", logs());
    let status = wait_timeout(&mut child, Duration::from_secs(180)).expect("the campaign ends");
    let lines = progress(&log);
    let last = lines.last().unwrap();
    assert!(status.success(), "{last:?}\n{}", logs());
    assert_eq!(last.state, CampaignState::Done, "{last:?}");
    let recorder_log = std::fs::read_to_string(d.join("recorder.log")).unwrap();
    let discarded: Vec<&str> = recorder_log
        .lines()
        .filter(|l| l.contains("discarded:"))
        .collect();
    assert!(
        discarded
            .iter()
            .any(|l| l.contains("the cameras do not see the beacon")
                && l.contains("LEDs at full brightness")
                && l.contains("again from zero")),
        "{discarded:?}"
    );
    let samples = read_dataset(&file).unwrap().samples;
    assert_eq!(samples.len() as u64, last.recorded, "{last:?}");
    assert!(last.recorded >= 3 && last.failures >= 1, "{last:?}");
    // Three tries of at most 2 s of rig time each, with a refill between:
    // far below the two 10 s timeouts of before.
    assert!(
        took < Duration::from_secs(15),
        "the lost index took {took:?}"
    );
    println!(
        "FIGURES hidden index discarded {:.1} s after the sphere was hidden; {} of 4 samples measured; {discarded:?}",
        took.as_secs_f64(),
        last.recorded
    );
}
