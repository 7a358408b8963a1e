//! The recorder end to end on the simulated rig (`paul-sim`, `paul-valves`
//! and `paul-recorder`, at 10× real time, poses from the sim's truth): a
//! 20-sample campaign recorded alongside a recording of its samples; a
//! campaign whose recorder is SIGKILLed, restarted and resumed (no index
//! twice, at most one missing, the file read by Python `mcap`); the recording
//! replayed at rate 4 (every message, in order); a campaign with no rig, no
//! gateway or no triangulator says what it waits for and gives up with a
//! readable file; an adaptive campaign waits for the solver, then measures
//! where it suggests while the solver takes its samples live.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use paul_common::dataset::{read_dataset, read_raw};
use paul_common::msg::{CampaignProgress, CampaignState};
use paul_integration::*;

fn ok(out: Output) -> Output {
    assert!(out.status.success(), "{out:?}");
    out
}

fn logs(dir: &Path) -> String {
    service_logs(dir, &["sim", "valves", "recorder"])
}

/// Waits for the gateway to see the bench (re-arming a start-up latch).
fn wait_for_bench(cfg: &Path, dir: &Path) {
    let t0 = Instant::now();
    loop {
        let out = paulctl(cfg, &["valves", "state", "--json"], Duration::from_secs(30));
        if out.status.success() {
            let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            if v["connected"] == true && v["latched_fault"].is_null() {
                return;
            }
            if v["connected"] == true {
                paulctl(cfg, &["valves", "rearm"], Duration::from_secs(30));
            }
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "the gateway never connected\n{}",
            logs(dir)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The simulated rig at 10× real time in `d` (its rig file, the sim and
/// the gateway), the gateway connected to the bench.
fn rig_at_10x(d: &Path) -> (PathBuf, [Guard; 2]) {
    let cfg = scaled_config(d, 10.0);
    let sim = start_service(&cfg, "sim", d);
    let valves = start_service(&cfg, "valves", d);
    wait_for_bench(&cfg, d);
    (cfg, [sim, valves])
}

fn status(cfg: &Path) -> serde_json::Value {
    let out = ok(paulctl(
        cfg,
        &["campaign", "status", "--json"],
        Duration::from_secs(30),
    ));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v
}

fn python_count(file: &Path) -> usize {
    let script = "import sys\nfrom mcap.reader import make_reader\nn=0\nwith open(sys.argv[1],'rb') as f:\n    for schema, channel, message in make_reader(f).iter_messages(topics=['paul/dataset/sample']):\n        n+=1\nprint(n)";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(file)
        .output()
        .expect("python3");
    assert!(out.status.success(), "python mcap: {out:?}");
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap()
}

fn indices(file: &Path) -> Vec<u64> {
    read_dataset(file)
        .unwrap()
        .samples
        .iter()
        .map(|s| s.index)
        .collect()
}

#[test]
fn campaigns_record_resume_and_replay_on_the_simulated_rig() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (cfg, _rig) = rig_at_10x(d);
    let mut recorder = start_service(&cfg, "recorder", d);
    let long = Duration::from_secs(600);
    // The recorder may still be joining the rig (its queryables come just
    // after its liveliness token): wait until it answers.
    wait_for(Duration::from_secs(30), Duration::from_millis(200), || {
        let s = paulctl(
            &cfg,
            &["record", "status", "--json"],
            Duration::from_secs(10),
        );
        s.status.success().then_some(())
    })
    .unwrap_or_else(|| panic!("the recorder never answered\n{}", logs(d)));

    // A recording of the campaign's samples and progress, beside it.
    let rec_prefix = d.join("samples-rec");
    ok(paulctl(
        &cfg,
        &[
            "record",
            "start",
            "paul/dataset/sample",
            "paul/recorder/progress",
            "--out",
            rec_prefix.to_str().unwrap(),
        ],
        Duration::from_secs(30),
    ));

    // 1. Twenty samples end to end.
    let c20 = d.join("c20.mcap");
    let out = paulctl(
        &cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "20",
            "--t-max-ms",
            "1000",
            "--seed",
            "5",
            "--out",
            c20.to_str().unwrap(),
            "--pose-source",
            "truth",
            "--follow",
        ],
        long,
    );
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "{out:?}\n{}", logs(d));
    println!("{text}");
    let p = status(&cfg).clone();
    assert_eq!(p["state"], "done", "{p}");
    let got = indices(&c20);
    let failures = p["failures"].as_u64().unwrap();
    assert_eq!(got.len() as u64 + failures, 20, "{p}");
    assert!(got.windows(2).all(|w| w[0] < w[1]), "{got:?}");
    let ds = read_dataset(&c20).unwrap();
    assert!(ds.report.is_complete());
    assert!(ds
        .samples
        .iter()
        .all(|s| s.source == paul_common::msg::SampleSource::Truth));
    assert!(ds.samples.iter().all(|s| s.settle_ms > 0.0));
    assert_eq!(python_count(&c20), got.len());
    let rig_s = p["rig_s"].as_f64().unwrap();
    println!(
        "FIGURES 20-sample campaign: {} recorded, {failures} discarded, {} retries, rig {rig_s:.1} s, {:.2} rig-s per sample, {:.0} samples per rig-hour, wall {:.1} s, file {} bytes",
        got.len(),
        p["retries"],
        rig_s / got.len().max(1) as f64,
        p["samples_per_rig_hour"].as_f64().unwrap(),
        p["wall_s"].as_f64().unwrap(),
        std::fs::metadata(&c20).unwrap().len()
    );
    // The same times straight from the physics (`paulctl dataset generate`'s
    // generator, no measurement noise): within the rig's repeatability.
    let loaded = paul_common::RigConfig::load(&cfg).unwrap();
    let params = loaded.rig.sim.clone().unwrap_or_default();
    let arm = paul_twin::physics::Arm::new(&params, loaded.rig.arm.segments).unwrap();
    let mut generator = paul_twin::generator::Generator::new(
        arm,
        paul_twin::generator::GeneratorConfig {
            noise_mm: 0.0,
            ..Default::default()
        },
    );
    let apart: Vec<f64> = ds
        .samples
        .iter()
        .map(|s| {
            let times: Vec<f64> = s.times_pct.iter().map(|p| p * s.t_max_ms / 100.0).collect();
            let g = generator.measure(&times);
            paul_common::geometry::distance_mm(g.position_mm, s.position_mm)
        })
        .collect();
    let mean = apart.iter().sum::<f64>() / apart.len() as f64;
    let max = apart.iter().copied().fold(0.0, f64::max);
    println!("FIGURES campaign vs generator, same times: tips {mean:.2} mm apart on average, {max:.2} mm at most");
    // Flow noise alone (1 % per fill) moves the tip about 1.2 mm; the slow
    // leak while the arm settles and the settling window's residual swing
    // add the rest.
    assert!(mean < 2.5, "campaign and generator disagree: {apart:?}");
    let rec = ok(paulctl(
        &cfg,
        &["record", "stop", "--json"],
        Duration::from_secs(30),
    ));
    let rec: serde_json::Value = serde_json::from_slice(&rec.stdout).unwrap();
    let rec_file = PathBuf::from(rec["files"][0].as_str().unwrap());

    // 2. Killed in the middle, restarted, resumed.
    let ck = d.join("ckill.mcap");
    ok(paulctl(
        &cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "12",
            "--t-max-ms",
            "1000",
            "--seed",
            "9",
            "--out",
            ck.to_str().unwrap(),
            "--pose-source",
            "truth",
        ],
        Duration::from_secs(60),
    ));
    // A second campaign is refused, naming the first.
    let second = paulctl(
        &cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "3",
            "--t-max-ms",
            "500",
            "--out",
            d.join("other.mcap").to_str().unwrap(),
            "--pose-source",
            "truth",
        ],
        Duration::from_secs(60),
    );
    assert!(!second.status.success());
    assert!(
        String::from_utf8_lossy(&second.stderr).contains("ckill"),
        "{second:?}"
    );
    let t0 = Instant::now();
    while status(&cfg)["recorded"].as_u64().unwrap_or(0) < 4 {
        assert!(t0.elapsed() < Duration::from_secs(300), "{}", logs(d));
        std::thread::sleep(Duration::from_millis(300));
    }
    recorder.0.kill().unwrap();
    recorder.0.wait().unwrap();
    let before = indices(&ck);
    assert!(before.len() >= 4, "{before:?}");
    let mut recorder2 = start_service(&cfg, "recorder", d);
    // The restarted recorder joins the network first.
    let t0 = Instant::now();
    let out = loop {
        let out = paulctl(
            &cfg,
            &[
                "campaign",
                "resume",
                "--out",
                ck.to_str().unwrap(),
                "--follow",
            ],
            long,
        );
        let absent = String::from_utf8_lossy(&out.stderr).contains("no answer");
        if !absent || t0.elapsed() > Duration::from_secs(30) {
            break out;
        }
        std::thread::sleep(Duration::from_millis(300));
    };
    assert!(out.status.success(), "{out:?}\n{}", logs(d));
    let after = indices(&ck);
    let unique: BTreeSet<u64> = after.iter().copied().collect();
    assert_eq!(unique.len(), after.len(), "no index twice: {after:?}");
    let p = status(&cfg).clone();
    let failures = p["failures"].as_u64().unwrap();
    let missing = 12 - after.len() as u64 - failures;
    assert!(missing <= 1, "{after:?} {p}");
    assert!(before.iter().all(|i| unique.contains(i)));
    assert_eq!(python_count(&ck), after.len());
    println!(
        "FIGURES kill/resume: {} before the kill, {} after, {failures} discarded, {missing} missing, file {} bytes",
        before.len(),
        after.len(),
        std::fs::metadata(&ck).unwrap().len()
    );

    // 3. Replay at rate 4: every message, in order.
    let recorded = read_raw(&rec_file).unwrap().messages;
    assert!(recorded.len() >= 20, "{}", recorded.len());
    let rt = tokio::runtime::Runtime::new().unwrap();
    let loaded = paul_common::config::RigConfig::load(&cfg).unwrap();
    let listen = format!("tcp/127.0.0.1:{}", free_port());
    let received = rt.block_on(async {
        // Peers do not route between two tools: the player connects to us.
        let zargs = paul_common::session::ZenohArgs {
            listen: vec![listen.clone()],
            ..Default::default()
        };
        let session =
            paul_common::session::open(&loaded, paul_common::session::Participant::Tool, &zargs)
                .await
                .unwrap();
        let sub = session
            .declare_subscriber("paul/dataset/sample")
            .await
            .unwrap();
        let sub2 = session
            .declare_subscriber("paul/recorder/progress")
            .await
            .unwrap();
        // No pause here: the player waits until it sees these subscribers.
        let file = rec_file.clone();
        let cfg2 = cfg.clone();
        let connect = listen.clone();
        let player = tokio::task::spawn_blocking(move || {
            paulctl(
                &cfg2,
                &[
                    "replay",
                    file.to_str().unwrap(),
                    "--rate",
                    "4",
                    "-e",
                    &connect,
                ],
                Duration::from_secs(300),
            )
        });
        let mut got = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(300);
        while got.len() < recorded.len() && Instant::now() < deadline {
            tokio::select! {
                Ok(s) = sub.recv_async() => got.push(s.payload().to_bytes().into_owned()),
                Ok(s) = sub2.recv_async() => got.push(s.payload().to_bytes().into_owned()),
                _ = tokio::time::sleep(Duration::from_secs(5)) => {}
            }
        }
        let out = player.await.unwrap();
        assert!(out.status.success(), "{out:?}");
        got
    });
    let expected: Vec<Vec<u8>> = recorded.iter().map(|m| m.data.clone()).collect();
    let samples = |v: &[Vec<u8>]| -> Vec<Vec<u8>> {
        v.iter()
            .filter(|b| b.starts_with(b"{\"rig\""))
            .cloned()
            .collect()
    };
    assert_eq!(received.len(), expected.len());
    assert_eq!(samples(&received), samples(&expected), "samples in order");
    println!(
        "FIGURES replay: {} messages at rate 4, recording {} bytes",
        received.len(),
        std::fs::metadata(&rec_file).unwrap().len()
    );
    let _ = recorder2.0.kill();
}

#[test]
fn a_campaign_without_a_rig_says_what_it_waits_for_and_gives_up() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 1.0);
    let _recorder = start_service(&cfg, "recorder", d);
    let out_file = d.join("alone.mcap");
    let (lines, out) = campaign_once_the_recorder_is_up(&cfg, &out_file, "truth", "uniform");
    assert_waited_and_gave_up(&lines, &out, &out_file, "paul/sim/truth", "paul-sim");
    // A foreign file to replay or merge is named.
    let foreign = dir.path().join("foreign.mcap");
    std::fs::write(&foreign, b"hello").unwrap();
    for args in [
        vec!["replay", foreign.to_str().unwrap()],
        vec![
            "dataset",
            "merge",
            foreign.to_str().unwrap(),
            "-o",
            "/tmp/never.mcap",
        ],
    ] {
        let out = paulctl(&cfg, &args, Duration::from_secs(60));
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("foreign.mcap"), "{err}");
    }
}

/// `paulctl campaign start … --follow --json` with `--wait-s 3`: every
/// progress line, and the exit status.
fn campaign_alone(
    cfg: &Path,
    out_file: &Path,
    pose_source: &str,
    strategy: &str,
) -> (Vec<CampaignProgress>, Output) {
    let out = paulctl(
        cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "5",
            "--t-max-ms",
            "800",
            "--strategy",
            strategy,
            "--out",
            out_file.to_str().unwrap(),
            "--pose-source",
            pose_source,
            "--wait-s",
            "3",
            "--follow",
            "--json",
        ],
        Duration::from_secs(120),
    );
    let lines = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str::<CampaignProgress>(l).ok())
        .collect();
    (lines, out)
}

/// [`campaign_alone`], retried while the recorder itself is not up yet (it
/// makes the file first).
fn campaign_once_the_recorder_is_up(
    cfg: &Path,
    out_file: &Path,
    pose_source: &str,
    strategy: &str,
) -> (Vec<CampaignProgress>, Output) {
    wait_for(Duration::from_secs(30), Duration::from_millis(300), || {
        let got = campaign_alone(cfg, out_file, pose_source, strategy);
        out_file.exists().then_some(got)
    })
    .unwrap_or_else(|| panic!("the recorder never started a campaign"))
}

/// Asserts that a campaign said it waited for `key` of `service`, then gave
/// up with a non-zero exit and a readable, empty file.
fn assert_waited_and_gave_up(
    lines: &[CampaignProgress],
    out: &Output,
    file: &Path,
    key: &str,
    service: &str,
) {
    assert!(!out.status.success(), "{out:?}");
    let waited = lines.iter().filter_map(|p| p.waiting_for.as_deref());
    assert!(
        waited
            .clone()
            .any(|w| w.contains(key) && w.contains(service)),
        "never said it waited for {key} ({service}): {:?}\n{out:?}",
        waited.collect::<Vec<_>>()
    );
    let last = lines.last().expect("no progress line");
    assert_eq!(last.state, CampaignState::Failed, "{out:?}");
    let error = last.error.as_deref().unwrap_or_default();
    assert!(error.contains("gave up") && error.contains(key), "{error}");
    let d = read_dataset(file).unwrap();
    assert!(d.report.is_complete() && d.samples.is_empty());
}

#[test]
fn a_campaign_names_the_absent_gateway_then_the_absent_triangulator() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 10.0);
    let _sim = start_service(&cfg, "sim", d);
    let _recorder = start_service(&cfg, "recorder", d);
    // The sim's truth flows but no gateway answers: the campaign waits for it.
    let no_gateway = d.join("no-gateway.mcap");
    let (lines, out) = campaign_once_the_recorder_is_up(&cfg, &no_gateway, "truth", "uniform");
    assert_waited_and_gave_up(
        &lines,
        &out,
        &no_gateway,
        "paul/valves/command",
        "paul-valves",
    );
    // With the gateway up but no triangulator, a camera campaign waits for
    // the beacon poses.
    let _valves = start_service(&cfg, "valves", d);
    wait_for_bench(&cfg, d);
    let no_triangulator = d.join("no-triangulator.mcap");
    let (lines, out) = campaign_alone(&cfg, &no_triangulator, "beacon", "uniform");
    assert_waited_and_gave_up(
        &lines,
        &out,
        &no_triangulator,
        "paul/beacon/pose",
        "paul-triangulator",
    );
}

/// Time vectors of a dataset, ms.
fn times_ms(file: &Path) -> Vec<Vec<f64>> {
    read_dataset(file)
        .unwrap()
        .samples
        .iter()
        .map(|s| s.times_pct.iter().map(|p| p * s.t_max_ms / 100.0).collect())
        .collect()
}

/// Samples per bladder pattern (which bladder of each segment is at zero,
/// base 3) of `times`.
fn per_pattern(times: &[Vec<f64>]) -> [usize; 27] {
    let mut n = [0; 27];
    for t in times {
        let p = t.chunks(3).fold(0, |p, s| {
            3 * p + s.iter().position(|&v| v == 0.0).expect("a bladder at zero")
        });
        n[p] += 1;
    }
    n
}

#[test]
fn adaptive_campaigns_wait_for_the_solver_then_measure_where_it_suggests() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (cfg, _rig) = rig_at_10x(d);
    let _recorder = start_service(&cfg, "recorder", d);
    // No solver: the campaign says it waits for one, then gives up.
    let no_solver = d.join("no-solver.mcap");
    let (lines, out) = campaign_once_the_recorder_is_up(&cfg, &no_solver, "truth", "adaptive");
    assert_waited_and_gave_up(
        &lines,
        &out,
        &no_solver,
        "paul/solver/suggest",
        "paul-solver",
    );
    assert!(lines
        .iter()
        .all(|p| p.strategy == paul_common::msg::CampaignStrategy::Adaptive));

    // With the solver (the shipped dataset): twelve samples where it suggests.
    let _solver = start_service(&cfg, "solver", d);
    let file = d.join("adaptive.mcap");
    let out = paulctl(
        &cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "12",
            "--t-max-ms",
            "1000",
            "--strategy",
            "adaptive",
            "--out",
            file.to_str().unwrap(),
            "--pose-source",
            "truth",
            "--follow",
        ],
        Duration::from_secs(600),
    );
    let solver_log = std::fs::read_to_string(d.join("solver.log")).unwrap_or_default();
    assert!(
        out.status.success(),
        "{out:?}\n{}--- solver:\n{solver_log}",
        logs(d)
    );
    let p = status(&cfg);
    assert_eq!(
        (&p["state"], &p["strategy"]),
        (&"done".into(), &"adaptive".into()),
        "{p}"
    );
    let picks = times_ms(&file);
    let recorded = picks.len() as u64;
    assert_eq!(recorded + p["failures"].as_u64().unwrap(), 12, "{p}");
    for t in &picks {
        assert!(t.iter().all(|v| (0.0..1000.0).contains(v)), "{t:?}");
        assert!(
            t.chunks(3)
                .all(|s| s.iter().filter(|&&v| v > 0.0).count() <= 2),
            "{t:?}"
        );
    }
    // The suggestions even out the shipped table: they go to the bladder
    // patterns it holds fewest samples of (water-filling: no pattern that got
    // a pick ends up with more than one sample more than any other pattern).
    let shipped = times_ms(&root().join("recordings/sim-paul-1200.mcap"));
    let have = per_pattern(&shipped);
    let got = per_pattern(&picks);
    let top = (0..27)
        .filter(|&p| got[p] > 0)
        .map(|p| have[p] + got[p])
        .max()
        .unwrap();
    println!(
        "FIGURES adaptive campaign: {recorded} samples; table per pattern {have:?}, picks {got:?}"
    );
    assert!(
        (0..27).all(|p| have[p] + got[p] + 1 >= top),
        "table {have:?}, picks {got:?}"
    );
    // The solver took the campaign's samples live: its table grew by them.
    let rig = paul_common::RigConfig::load(&cfg).unwrap();
    let rt = tokio::runtime::Runtime::new().unwrap();
    let rows = rt.block_on(async {
        let session = paul_common::session::open(
            &rig,
            paul_common::session::Participant::Tool,
            &Default::default(),
        )
        .await
        .unwrap();
        let key = paul_common::Keys::new(rig.rig.rig.namespace.clone()).solver_info();
        let deadline = Instant::now() + Duration::from_secs(30);
        loop {
            let info = paul_common::query::query::<paul_common::msg::SolverInfo>(
                &session,
                &key,
                &(),
                Duration::from_secs(5),
            )
            .await;
            let rows = info.map(|i| i.samples).unwrap_or(0);
            if rows == shipped.len() as u64 + recorded || Instant::now() > deadline {
                let _ = session.close().await;
                return rows;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });
    assert_eq!(
        rows,
        shipped.len() as u64 + recorded,
        "the solver's table: the shipped dataset and the campaign's samples"
    );
}
