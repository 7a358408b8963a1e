//! `cargo build --release --workspace --bins && cargo bench -p paul-integration --bench rates`
//! (or `cargo test -p paul-integration --bench rates` against the debug build):
//! the simulated rig's streams on this machine, each beside the rate it is
//! configured for. `paul-sim`, the gateway (it lights the beacon),
//! `paul-camera` for cam0 and cam1 and `paul-triangulator` run as their own
//! processes, the arm at rest; over `PAUL_BENCH_S` seconds (default 10) it
//! counts the truth samples and the beacon poses a subscriber receives, and
//! each process's CPU share and each camera's dropped frames. The speed the
//! tests once asserted (truth ≥ 80 Hz, poses ≥ 25/s, the camera's CPU) is
//! printed here instead; the last line has the figures.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed run

use std::time::{Duration, Instant};

use paul_common::msg::{BeaconPose, CameraInfo, SimTruth, ValveCommand, ValveReply};
use paul_common::query::query;
use paul_common::session::{open, Participant, ZenohArgs};
use paul_common::{Keys, RigConfig};
use paul_integration::*;
use zenoh::handlers::RingChannel;

fn main() {
    let window = Duration::from_secs_f64(
        std::env::var("PAUL_BENCH_S")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(10.0),
    );
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    let procs = [
        (
            "paul-sim",
            spawn_service(&cfg, &["paul-sim"], &d.join("sim.log")),
        ),
        (
            "paul-valves",
            spawn_service(&cfg, &["paul-valves"], &d.join("valves.log")),
        ),
        (
            "cam0",
            spawn_service(
                &cfg,
                &["paul-camera", "--camera", "cam0"],
                &d.join("cam0.log"),
            ),
        ),
        (
            "cam1",
            spawn_service(
                &cfg,
                &["paul-camera", "--camera", "cam1"],
                &d.join("cam1.log"),
            ),
        ),
        (
            "paul-triangulator",
            spawn_service(&cfg, &["paul-triangulator"], &d.join("triangulator.log")),
        ),
    ];
    let loaded = RigConfig::load(&cfg).unwrap();
    let keys = Keys::new(loaded.rig.rig.namespace.clone());
    let fps = loaded.rig.cameras[0].fps;
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let session = open(&loaded, Participant::Tool, &ZenohArgs::default())
            .await
            .unwrap();
        let lit = ValveCommand::Led { rgb: [255, 255, 255] };
        let deadline = Instant::now() + Duration::from_secs(60);
        while let Err(e) =
            query::<ValveReply>(&session, &keys.valves_command(), &lit, Duration::from_secs(5))
                .await
        {
            assert!(Instant::now() < deadline, "LEDs not lit within 60 s: {e}");
            tokio::time::sleep(Duration::from_millis(250)).await;
        }
        let poses = session
            .declare_subscriber(keys.beacon_pose())
            .with(RingChannel::new(8192))
            .await
            .unwrap();
        let truth = session
            .declare_subscriber(keys.sim_truth())
            .with(RingChannel::new(8192))
            .await
            .unwrap();
        let first_valid = Instant::now() + Duration::from_secs(90);
        loop {
            let s = tokio::time::timeout_at(first_valid.into(), poses.recv_async())
                .await
                .expect("no valid pose within 90 s")
                .unwrap();
            let p: BeaconPose = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            if p.valid {
                break;
            }
        }
        let info = |cam: &'static str| {
            let (session, key) = (session.clone(), keys.camera_info(cam));
            async move {
                query::<CameraInfo>(&session, &key, &(), Duration::from_secs(5))
                    .await
                    .unwrap()
            }
        };
        let before = [info("cam0").await, info("cam1").await];
        while let Ok(Some(_)) = poses.try_recv() {}
        while let Ok(Some(_)) = truth.try_recv() {}
        let cpu0: Vec<f64> = procs.iter().map(|(_, g)| cpu_seconds(g.0.id())).collect();
        let t0 = Instant::now();
        let (mut n_truth, mut n_poses, mut n_valid) = (0usize, 0usize, 0usize);
        let mut stamps = Vec::new();
        while t0.elapsed() < window {
            tokio::select! {
                Ok(s) = truth.recv_async() => {
                    let t: SimTruth = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                    stamps.push(t.stamp_ns);
                    n_truth += 1;
                }
                Ok(s) = poses.recv_async() => {
                    let p: BeaconPose = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
                    n_poses += 1;
                    n_valid += usize::from(p.valid);
                }
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
        }
        let secs = t0.elapsed().as_secs_f64();
        let after = [info("cam0").await, info("cam1").await];
        let _ = session.close().await;

        let mut gaps: Vec<f64> = stamps
            .windows(2)
            .map(|w| w[1].saturating_sub(w[0]) as f64 / 1e6)
            .collect();
        gaps.sort_by(f64::total_cmp);
        let period_ms = gaps.get(gaps.len() / 2).copied().unwrap_or(f64::NAN);
        println!(
            "truth: {:.1} samples/s received; the sim publishes every {period_ms:.2} ms of its stamps ({:.1} Hz)",
            n_truth as f64 / secs,
            1000.0 / period_ms
        );
        println!(
            "poses: {:.1}/s received ({:.1} % valid), cameras configured at {fps} fps",
            n_poses as f64 / secs,
            100.0 * n_valid as f64 / n_poses.max(1) as f64
        );
        for (b, a) in before.iter().zip(&after) {
            println!(
                "camera {}: {} frames, {} dropped in {secs:.1} s ({:.1} fps of {} fps); detect p50 {:.2} ms, p99 {:.2} ms",
                a.cam,
                a.frames - b.frames,
                a.dropped - b.dropped,
                (a.frames - b.frames) as f64 / secs,
                a.fps_target,
                a.detect_ms.p50,
                a.detect_ms.p99
            );
        }
        let shares: Vec<String> = procs
            .iter()
            .zip(&cpu0)
            .map(|((name, g), c0)| {
                format!("{name} {:.0} %", 100.0 * (cpu_seconds(g.0.id()) - c0) / secs)
            })
            .collect();
        println!("CPU of one core: {}", shares.join(", "));
        println!(
            "FIGURES rates over {secs:.1} s at rest: truth {:.1}/s (sim period {period_ms:.2} ms), poses {:.1}/s at {fps} fps cameras, {}",
            n_truth as f64 / secs,
            n_poses as f64 / secs,
            shares.join(", ")
        );
    });
    drop(procs);
}
