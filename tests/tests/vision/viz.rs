//! The live view end to end: `paul-viz` on the simulated rig (`paul-sim`,
//! `paul-valves`, both `paul-camera`s, `paul-triangulator`, the recorder),
//! with a Foxglove WebSocket client written in Python
//! (`tests/python/foxglove_client.py`, the `websockets` package, subprotocol
//! `foxglove.sdk.v1`). The scene's sphere centres match `<ns>/sim/truth`
//! within 2 mm, the scene comes at >= 20 Hz while a second client never
//! reads, malformed client messages are ignored (logged, and answered with a
//! status), a service that is down shows as a status message, and the
//! recorder's MCAP holds the same scene topics with Foxglove's schema names
//! (read by Python `mcap`). A port in use gives a one-line error naming it
//! and exit status 2.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_common::config::RigConfig;
use paul_common::msg::{SimTruth, ValveCommand, ValveReply};
use paul_common::query::query;
use paul_common::session::{open, Participant, ZenohArgs};
use paul_common::Keys;
use paul_integration::*;
use serde::Deserialize;

/// The Python client's report (`measure` mode), as it prints it.
#[derive(Debug, Deserialize)]
struct Report {
    server: String,
    schemas: BTreeMap<String, String>,
    counts: BTreeMap<String, u64>,
    rates_hz: BTreeMap<String, f64>,
    bytes_per_s: BTreeMap<String, f64>,
    total_bytes_per_s: f64,
    seconds: f64,
    statuses: Vec<String>,
    scenes: Vec<SceneSpheres>,
}

/// One scene's beacon, metres.
#[derive(Debug, Deserialize)]
struct SceneSpheres {
    stamp_ns: u64,
    green: [f64; 3],
    red: [f64; 3],
    blue: [f64; 3],
}

fn client() -> PathBuf {
    root().join("tests/python/foxglove_client.py")
}

fn logs(dir: &Path) -> String {
    service_logs(
        dir,
        &[
            "sim",
            "valves",
            "cam0",
            "cam1",
            "triangulator",
            "recorder",
            "viz",
        ],
    )
}

fn paulctl(cfg: &Path, args: &[&str]) -> std::process::Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        Duration::from_secs(30),
    )
}

/// The schema name of each topic in an MCAP file, read by Python `mcap`.
fn mcap_schemas(file: &Path) -> BTreeMap<String, String> {
    let script = "import sys, json\nfrom mcap.reader import make_reader\nout={}\nwith open(sys.argv[1],'rb') as f:\n    for schema, channel, message in make_reader(f).iter_messages():\n        out.setdefault(channel.topic + ' ' + (schema.name if schema else ''), 0)\n        out[channel.topic + ' ' + (schema.name if schema else '')] += 1\nprint(json.dumps(out))";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(file)
        .output()
        .expect("python3");
    assert!(out.status.success(), "python mcap: {out:?}");
    let counts: BTreeMap<String, u64> = serde_json::from_slice(&out.stdout).unwrap();
    counts
        .into_keys()
        .filter_map(|k| {
            let (topic, schema) = k.split_once(' ')?;
            Some((topic.to_owned(), schema.to_owned()))
        })
        .collect()
}

#[test]
fn foxglove_sees_the_simulated_rig_live_and_recorded() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    let loaded = RigConfig::load(&cfg).unwrap();
    let keys = Keys::new(loaded.rig.rig.namespace.clone());
    let port = loaded.rig.viz.port;
    let url = format!("ws://127.0.0.1:{port}");

    let _sim = spawn_service(&cfg, &["paul-sim"], &d.join("sim.log"));
    let _valves = spawn_service(&cfg, &["paul-valves"], &d.join("valves.log"));
    let _cameras = spawn_cameras(&cfg, d);
    let _tri = spawn_service(&cfg, &["paul-triangulator"], &d.join("triangulator.log"));
    let _recorder = spawn_service(&cfg, &["paul-recorder"], &d.join("recorder.log"));
    let viz = spawn_service(&cfg, &["paul-viz"], &d.join("viz.log"));
    let viz_pid = viz.0.id();

    let rt = tokio::runtime::Runtime::new().unwrap();
    let truths: HashMap<u64, SimTruth> = rt.block_on(async {
        let session = open(&loaded, Participant::Tool, &ZenohArgs::default())
            .await
            .unwrap();
        // The bench starts with the beacon's LEDs off: light them, so the
        // cameras see the spheres.
        let lit = ValveCommand::Led { rgb: [255, 255, 255] };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let r = query::<ValveReply>(&session, &keys.valves_command(), &lit, Duration::from_secs(5)).await;
            match r {
                Ok(_) => break,
                Err(e) if Instant::now() > deadline => panic!("LEDs not lit within 60 s: {e}\n{}", logs(d)),
                Err(_) => tokio::time::sleep(Duration::from_millis(250)).await,
            }
        }
        // Wait for the viewer's server (its port accepts connections).
        assert!(
            wait_until_async(Duration::from_secs(60), || {
                std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
            })
            .await,
            "paul-viz never listened on {port}\n{}",
            logs(d)
        );
        // And for blobs from both cameras (they render from the truth).
        let blobs = session
            .declare_subscriber(keys.camera_blobs("cam1"))
            .with(zenoh::handlers::RingChannel::new(16))
            .await
            .unwrap();
        assert!(
            tokio::time::timeout(Duration::from_secs(60), blobs.recv_async()).await.is_ok(),
            "no blobs from cam1\n{}",
            logs(d)
        );
        drop(blobs);

        // Record the scene's sources while the clients watch.
        let rec = d.join("scene-rec");
        let out = paulctl(
            &cfg,
            &[
                "record",
                "start",
                "paul/sim/truth",
                "paul/beacon/pose",
                "paul/camera/*/blobs",
                "--out",
                rec.to_str().unwrap(),
            ],
        );
        assert!(out.status.success(), "{out:?}\n{}", logs(d));

        let truth_sub = session
            .declare_subscriber(keys.sim_truth())
            .with(zenoh::handlers::RingChannel::new(8192))
            .await
            .unwrap();
        let window = 12.0;
        let mut staller = Command::new("python3")
            .arg(client())
            .args(["stall", &url, &format!("{}", window + 3.0)])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let cpu0 = cpu_seconds(viz_pid);
        let t0 = Instant::now();
        let measured = tokio::task::spawn_blocking({
            let url = url.clone();
            move || {
                run_with_timeout(
                    Command::new("python3")
                        .arg(client())
                        .args(["measure", &url, &format!("{window}")]),
                    Duration::from_secs(60),
                )
            }
        })
        .await
        .unwrap();
        let window_s = t0.elapsed().as_secs_f64();
        let cpu = (cpu_seconds(viz_pid) - cpu0) / window_s;
        let _ = staller.kill();
        let _ = staller.wait();
        assert!(measured.status.success(), "client: {measured:?}\n{}", logs(d));
        let report: Report = serde_json::from_slice(&measured.stdout)
            .unwrap_or_else(|e| panic!("client report: {e}: {}", String::from_utf8_lossy(&measured.stdout)));
        let mut truths = HashMap::new();
        while let Ok(Some(s)) = truth_sub.try_recv() {
            let t: SimTruth = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            truths.insert(t.stamp_ns, t);
        }

        let out = paulctl(&cfg, &["record", "stop", "--json"]);
        assert!(out.status.success(), "{out:?}");
        let status: paul_common::msg::RecordStatus = serde_json::from_slice(&out.stdout).unwrap();

        // 1. Foxglove's own schema names on the advertised topics.
        let expect = [
            ("paul/viz/scene", "foxglove.SceneUpdate"),
            ("paul/viz/pose", "foxglove.PoseInFrame"),
            ("paul/viz/transforms", "foxglove.FrameTransforms"),
            ("paul/camera/cam0/image", "foxglove.CompressedImage"),
            ("paul/camera/cam1/image", "foxglove.CompressedImage"),
            ("paul/camera/cam0/annotations", "foxglove.ImageAnnotations"),
            ("paul/camera/cam1/annotations", "foxglove.ImageAnnotations"),
            ("paul/camera/cam0/calibration", "foxglove.CameraCalibration"),
            ("paul/valves/state", "paul.ValveState"),
        ];
        for (topic, schema) in expect {
            assert_eq!(report.schemas.get(topic).map(String::as_str), Some(schema), "{topic}: {:?}", report.schemas);
        }
        assert!(report.server.starts_with("paul-viz"), "{}", report.server);
        // 2. Everything the layout shows arrives.
        for topic in [
            "paul/viz/scene",
            "paul/viz/pose",
            "paul/viz/transforms",
            "paul/camera/cam0/image",
            "paul/camera/cam1/image",
            "paul/camera/cam0/annotations",
            "paul/camera/cam1/annotations",
            "paul/valves/state",
            "paul/viz/health",
        ] {
            assert!(report.counts.get(topic).copied().unwrap_or(0) > 0, "nothing on {topic}: {:?}\n{}", report.counts, logs(d));
        }
        // 3. The scene at >= 20 Hz, with a stuck client connected beside.
        let scene_hz = report.rates_hz["paul/viz/scene"];
        assert!(scene_hz >= 20.0, "scene at {scene_hz:.1} Hz: {:?}", report.rates_hz);
        // 4. Its spheres where the truth says, within 2 mm.
        let (mut matched, mut worst) = (0, 0.0f64);
        for s in &report.scenes {
            let Some(t) = truths.get(&s.stamp_ns) else { continue };
            matched += 1;
            for (got, want) in [(s.green, t.spheres_mm.green), (s.red, t.spheres_mm.red), (s.blue, t.spheres_mm.blue)] {
                let err = (0..3).map(|i| (got[i] * 1000.0 - want[i]).powi(2)).sum::<f64>().sqrt();
                worst = worst.max(err);
            }
        }
        assert!(
            matched * 2 >= report.scenes.len() && matched > 100,
            "{matched} of {} scenes matched a truth by stamp ({} truths)",
            report.scenes.len(),
            truths.len()
        );
        assert!(worst <= 2.0, "a scene sphere {worst:.3} mm off the truth");
        // 5. A service that is down (the solver is not started) shows as a
        // status message, and so do the malformed messages; the stuck client
        // did not stop the viewer, nor did those messages.
        assert!(
            report.statuses.iter().any(|s| s.contains("down: solver")),
            "no status names the solver: {:?}",
            report.statuses
        );
        assert!(
            report.statuses.iter().any(|s| s.starts_with("Invalid message")),
            "malformed messages not answered: {:?}",
            report.statuses
        );
        assert!(is_running(viz_pid), "paul-viz died\n{}", logs(d));
        let viz_log = std::fs::read_to_string(d.join("viz.log")).unwrap();

        let image_bps: f64 = report
            .bytes_per_s
            .iter()
            .filter(|(t, _)| t.ends_with("/image"))
            .map(|(_, b)| b)
            .sum();
        let mut rates: Vec<String> = report.rates_hz.iter().map(|(t, r)| format!("{t} {r:.1} Hz")).collect();
        rates.sort();
        println!(
            "FIGURES paul-viz over {:.1} s, one reading client and one stuck client: {:.1} % of one core; \
             {:.0} kB/s to the reading client ({:.0} kB/s of it both camera images); truth at {:.1} Hz; {} scenes matched the truth, worst {worst:.3} mm; rates: {}; statuses: {:?}",
            report.seconds,
            cpu * 100.0,
            report.total_bytes_per_s / 1e3,
            image_bps / 1e3,
            truths.len() as f64 / window_s,
            matched,
            rates.join(", "),
            report.statuses,
        );
        println!("viz log tail:\n{}", viz_log.lines().rev().take(8).collect::<Vec<_>>().join("\n"));

        // 6. The recording holds the same scene topics, Foxglove's names.
        let file = status.files.first().cloned().unwrap();
        let schemas = mcap_schemas(&file);
        for (topic, schema) in [
            ("paul/viz/scene", "foxglove.SceneUpdate"),
            ("paul/viz/pose", "foxglove.PoseInFrame"),
            ("paul/viz/transforms", "foxglove.FrameTransforms"),
            ("paul/camera/cam0/annotations", "foxglove.ImageAnnotations"),
            ("paul/camera/cam1/annotations", "foxglove.ImageAnnotations"),
        ] {
            assert_eq!(schemas.get(topic).map(String::as_str), Some(schema), "{topic} in {}: {schemas:?}", file.display());
        }
        let _ = session.close().await;
        truths
    });
    assert!(!truths.is_empty());
}

#[test]
fn the_port_in_use_is_a_one_line_error() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let port = RigConfig::load(&cfg).unwrap().rig.viz.port;
    let _taken = std::net::TcpListener::bind(("127.0.0.1", port)).unwrap();
    let out = run_with_timeout(
        Command::new(bin("paul-viz")).arg("--config").arg(&cfg),
        Duration::from_secs(60),
    );
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .filter(|l| l.starts_with("paul-viz: error:"))
        .collect::<Vec<_>>();
    assert_eq!(line.len(), 1, "{err}");
    assert!(line[0].contains(&format!("127.0.0.1:{port}")), "{err}");
}
