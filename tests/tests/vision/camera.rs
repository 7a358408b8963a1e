//! One simulated camera as a separate process: `paul-sim` publishes the
//! truth, `paul-camera --camera cam0` renders it with the virtual camera and
//! publishes blobs for every frame. The blobs sit on the truth projected by
//! the same virtual camera, `info` answers with counts that add up, and a
//! sphere occluded through `<ns>/sim/control` leaves the blobs until revealed.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::collections::HashMap;
use std::time::{Duration, Instant};

use paul_common::config::RigConfig;
use paul_common::msg::{
    CameraBlobs, CameraInfo, CameraState, SimControl, SimFaults, SimTruth, Sphere, ValveCommand,
    ValveReply,
};
use paul_common::query::query;
use paul_common::session::{open, Participant, ZenohArgs};
use paul_common::Keys;
use paul_integration::*;

/// The blobs of `cam` received until `until` holds or `within` passes.
async fn collect(
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<zenoh::sample::Sample>>,
    within: Duration,
    mut until: impl FnMut(&[CameraBlobs]) -> bool,
) -> Vec<CameraBlobs> {
    let deadline = tokio::time::Instant::now() + within;
    let mut out = Vec::new();
    while !until(&out) {
        match tokio::time::timeout_at(deadline, sub.recv_async()).await {
            Ok(Ok(s)) => out.push(serde_json::from_slice(&s.payload().to_bytes()).unwrap()),
            _ => break,
        }
    }
    out
}

fn has(b: &CameraBlobs, s: Sphere) -> bool {
    b.blobs.iter().any(|x| x.color == s.key())
}

#[test]
fn a_simulated_camera_publishes_blobs_on_the_projected_truth() {
    let _alone = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let _sim = spawn_service(&cfg, &["paul-sim"], &dir.path().join("sim.log"));
    // The bench starts with the beacon's LEDs off: the gateway lights them.
    let _valves = spawn_service(&cfg, &["paul-valves"], &dir.path().join("valves.log"));
    let _camera = spawn_service(
        &cfg,
        &["paul-camera", "--camera", "cam0"],
        &dir.path().join("camera.log"),
    );
    let loaded = RigConfig::load(&cfg).unwrap();
    let keys = Keys::new(loaded.rig.rig.namespace.clone());
    let virtual_cam = paul_twin::render::default_cameras()[0].clone();
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let session = open(&loaded, Participant::Tool, &ZenohArgs::default()).await.unwrap();
        let lit = ValveCommand::Led { rgb: [255, 255, 255] };
        let deadline = Instant::now() + Duration::from_secs(60);
        loop {
            let r = query::<ValveReply>(&session, &keys.valves_command(), &lit, Duration::from_secs(5)).await;
            match r {
                Ok(_) => break,
                Err(e) if Instant::now() > deadline => panic!("LEDs not lit within 60 s: {e}"),
                Err(_) => tokio::time::sleep(Duration::from_millis(250)).await,
            }
        }
        // Ring buffers: a subscriber nobody reads for a while never blocks
        // the session (a full FIFO would stall the queries' replies too).
        let ring = || zenoh::handlers::RingChannel::new(4096);
        let blobs = session.declare_subscriber(keys.camera_blobs("cam0")).with(ring()).await.unwrap();
        let truth_sub = session.declare_subscriber(keys.sim_truth()).with(ring()).await.unwrap();

        // 1. Blobs arrive, one message per rendered frame, all three spheres.
        let first = collect(&blobs, Duration::from_secs(60), |b| b.last().is_some_and(|l| l.blobs.len() == 3)).await;
        assert!(first.last().is_some_and(|l| l.blobs.len() == 3), "no blobs within 60 s: see {}", dir.path().join("camera.log").display());
        let mut truths: HashMap<u64, SimTruth> = HashMap::new();
        let got = collect(&blobs, Duration::from_secs(20), |b| b.len() >= 60).await;
        while let Ok(Some(s)) = truth_sub.try_recv() {
            let t: SimTruth = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            truths.insert(t.stamp_ns, t);
        }
        assert!(got.len() >= 60, "{} blob messages in 20 s", got.len());
        for w in got.windows(2) {
            assert!(w[1].seq > w[0].seq && w[1].stamp_ns > w[0].stamp_ns, "{:?} then {:?}", w[0].seq, w[1].seq);
        }
        let (mut matched, mut worst) = (0, 0.0f64);
        for b in &got {
            assert_eq!(b.cam, "cam0");
            for s in Sphere::ALL {
                assert!(has(b, s), "frame {} lacks {s}: {b:?}", b.seq);
            }
            // The frame carries its truth's stamp: the same virtual camera
            // projects that truth onto the blobs.
            if let Some(t) = truths.get(&b.stamp_ns) {
                matched += 1;
                for blob in &b.blobs {
                    let s = Sphere::from_key(&blob.color).unwrap();
                    let p = virtual_cam.project(s.centre(&t.spheres_mm)).unwrap();
                    let e = (blob.u - p[0]).hypot(blob.v - p[1]);
                    assert!(e < blob.radius_px, "{s} at ({:.1}, {:.1}), truth {p:?}: {e:.2} px", blob.u, blob.v);
                    worst = worst.max(e);
                }
            }
        }
        assert!(matched >= got.len() / 2, "only {matched} of {} frames matched a truth stamp", got.len());

        // 2. info: the counts add up.
        let info_key = keys.camera_info("cam0");
        let info: CameraInfo = query(&session, &info_key, &(), Duration::from_secs(5)).await.unwrap();
        assert_eq!((info.cam.as_str(), info.state), ("cam0", CameraState::Running));
        assert_eq!((info.width, info.height), (1920, 1080));
        assert!(info.frames >= got.len() as u64, "{info:?}");
        assert_eq!(info.tracking_frames + info.full_frames, info.frames);
        for c in [info.candidates.green, info.candidates.red, info.candidates.blue] {
            assert_eq!(c.none + c.one + c.several, info.frames, "{c:?}");
            assert!(c.found > 0, "{c:?}");
        }
        assert!(info.calibration.file.is_some(), "{:?}", info.calibration);

        // The camera's CPU share and drops over time are a benchmark's
        // figures (`cargo bench -p paul-integration --bench rates`).
        println!(
            "FIGURES camera cam0 (sim, {} fps): {} frames, {} dropped; detect p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; {} tracking / {} full frames; worst blob error vs projected truth {worst:.2} px",
            info.fps_target,
            info.frames,
            info.dropped,
            info.detect_ms.p50,
            info.detect_ms.p99,
            info.detect_ms.max,
            info.tracking_frames,
            info.full_frames
        );

        // 3. Occluding red from cam0 removes it from cam0's blobs; revealing brings it back.
        let control = keys.sim_control();
        for (op, present) in [
            (SimControl::Occlude { camera: "cam0".into(), sphere: Sphere::Red }, false),
            (SimControl::Reveal { camera: "cam0".into(), sphere: Sphere::Red }, true),
        ] {
            let _: SimFaults = query(&session, &control, &op, Duration::from_secs(5)).await.unwrap();
            // Frames rendered before the request may still be in flight: wait
            // for ten frames in a row that show the change.
            let mut run = 0;
            let seen = collect(&blobs, Duration::from_secs(10), |b| {
                run = match b.last() {
                    Some(l) if has(l, Sphere::Red) == present => run + 1,
                    Some(_) => 0,
                    None => run,
                };
                run >= 10
            })
            .await;
            assert!(run >= 10, "{op:?}: red present={present} not seen in 10 frames in a row ({} frames)", seen.len());
            let last = seen.last().unwrap();
            assert!(has(last, Sphere::Green) && has(last, Sphere::Blue), "{last:?}");
        }
        let _ = session.close().await;
    });
}
