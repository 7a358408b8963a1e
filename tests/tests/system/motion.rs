//! The motion service as a process, asked over zenoh the way any tool asks
//! it (`paul-sim`, `paul-valves`, `paul-solver`, `paul-motion` at 4× real
//! time, poses from the sim's truth): a malformed request names its field;
//! an unreachable target moves nothing; a stop with nothing running says
//! so; a second move while one runs is `busy`, naming the first; a stop
//! ends the running move where it is; the solver or the gateway gone
//! mid-move stops the move with a reason and the service stays up; the
//! motion service SIGKILLed mid-move frees the valves within seconds; and
//! one driver at a time, both ways, with a campaign of the recorder.

use std::path::Path;
use std::process::Output;
use std::time::{Duration, Instant};

use paul_common::msg::{
    ErrorKind, MotionInfo, MoveEnd, MoveProgress, MoveReport, MoveRequest, MoveTarget, PoseSource,
    Steering, ValveState,
};
use paul_common::query::{query, QueryError};
use paul_integration::*;

fn ctl(cfg: &Path, args: &[&str]) -> Output {
    paulctl(cfg, args, Duration::from_secs(240))
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// A tool's zenoh session on the rig of `cfg`.
async fn session(cfg: &Path) -> zenoh::Session {
    let loaded = paul_common::RigConfig::load(cfg).unwrap();
    paul_common::session::open(
        &loaded,
        paul_common::session::Participant::Tool,
        &Default::default(),
    )
    .await
    .unwrap()
}

/// A closed-loop move on the truth that always corrects (a tolerance no
/// landing meets), so that it runs for several steps.
fn long_move(target: [f64; 3]) -> MoveRequest {
    MoveRequest::new(
        MoveTarget {
            position_mm: target,
            euler_zyx_deg: None,
        },
        Steering {
            closed_loop: true,
            tol_mm: 0.001,
            max_steps: 6,
            pose_source: PoseSource::Truth,
            wait_s: 2.0,
            ..Steering::default()
        },
    )
}

const TIMEOUT: Duration = Duration::from_secs(180);

async fn ask_move(s: &zenoh::Session, req: &MoveRequest) -> Result<MoveReport, QueryError> {
    query(s, "paul/motion/move", req, TIMEOUT).await
}

async fn info(s: &zenoh::Session) -> MotionInfo {
    query(s, "paul/motion/info", &(), Duration::from_secs(5))
        .await
        .unwrap()
}

type Progress =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;
type Moving = tokio::task::JoinHandle<Result<MoveReport, QueryError>>;

/// Waits for the first step of `moving` on `<ns>/motion/progress` (the move
/// is in flight); a move that ends first fails the test with its answer.
/// The later steps of the moves before it, still queued, are skipped: a
/// move's first step is its step 0, and each earlier move's step 0 was taken
/// by its own wait.
async fn first_step(sub: &Progress, moving: &mut Moving) -> MoveProgress {
    let step_zero = async {
        loop {
            let got = sub.recv_async().await.unwrap();
            let step: MoveProgress = serde_json::from_slice(&got.payload().to_bytes()).unwrap();
            if step.step == 0 {
                return step;
            }
        }
    };
    tokio::select! {
        got = tokio::time::timeout(Duration::from_secs(60), step_zero) => {
            got.expect("no first step on paul/motion/progress within 60 s")
        }
        done = moving => panic!("the move ended before its first step: {done:?}"),
    }
}

/// Whether `paulctl valves set` of all zeros goes through now.
fn valves_free(cfg: &Path) -> bool {
    ctl(
        cfg,
        &["valves", "set", "0", "0", "0", "0", "0", "0", "0", "0", "0"],
    )
    .status
    .success()
}

fn wait_alive(cfg: &Path, n: usize) {
    let started = Instant::now();
    while !text(&ctl(cfg, &["status"])).contains(&format!("{n} alive")) {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the rig did not come up: {}",
            text(&ctl(cfg, &["status"]))
        );
    }
}

#[test]
fn the_motion_service_refuses_bad_requests_and_survives_what_goes_away() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 4.0);
    let _sim = spawn_service(&cfg, &["paul-sim"], &d.join("sim.log"));
    let mut valves = spawn_service(&cfg, &["paul-valves"], &d.join("valves.log"));
    let mut solver = spawn_service(&cfg, &["paul-solver"], &d.join("solver.log"));
    let mut motion = spawn_service(&cfg, &["paul-motion"], &d.join("motion.log"));
    wait_alive(&cfg, 4);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let s = rt.block_on(session(&cfg));

    // A malformed request: the field named, nothing moved.
    let bad = |body: &str| -> String {
        let e = rt
            .block_on(query::<MoveReport>(
                &s,
                "paul/motion/move",
                &serde_json::from_str::<serde_json::Value>(body).unwrap(),
                Duration::from_secs(10),
            ))
            .unwrap_err();
        let r = e.reply().unwrap_or_else(|| panic!("{e}"));
        assert_eq!(r.error, ErrorKind::BadRequest, "{r}");
        r.detail.clone()
    };
    assert!(bad(r#"{"target": {"position_mm": [0, 0, -380]}, "tol": 1}"#).contains("`tol`"));
    assert!(bad(r#"{"closed_loop": true}"#).contains("`target`"));
    assert!(bad(r#"{"target": {"position_mm": [0, 0]}}"#).contains("target"));
    assert!(
        bad(r#"{"target": {"position_mm": [0, 0, -380]}, "max_steps": 99}"#)
            .contains("`max_steps`")
    );

    // Out of reach: the nearest reachable pose, nothing driven.
    let mut far = long_move([400.0, 0.0, -100.0]);
    far.steer.closed_loop = false;
    let r = rt.block_on(ask_move(&s, &far)).unwrap();
    assert_eq!(r.end, MoveEnd::Unreachable, "{r:?}");
    assert!(r.steps.is_empty() && r.predicted_error_mm > 50.0);

    // A stop with nothing running.
    let o = ctl(&cfg, &["motion", "stop"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("nothing is running"), "{}", text(&o));

    // A second move while one runs: busy, naming the first; then a stop
    // ends the first where it is.
    let progress = rt
        .block_on(async { s.declare_subscriber("paul/motion/progress").await })
        .unwrap();
    let mut first = rt.spawn({
        let s = s.clone();
        async move { ask_move(&s, &long_move([10.0, -60.0, -370.0])).await }
    });
    let step = rt.block_on(first_step(&progress, &mut first));
    assert_eq!(step.step, 0, "{step:?}");
    let running = rt.block_on(info(&s)).running.expect("a move is running");
    let e = rt
        .block_on(ask_move(&s, &long_move([0.0, 0.0, -380.0])))
        .unwrap_err();
    let r = e.reply().unwrap();
    assert_eq!(r.error, ErrorKind::Busy, "{r}");
    let job = running.split(':').next().unwrap().to_string();
    assert!(r.detail.contains(&job), "{} does not name {job}", r.detail);
    let o = ctl(&cfg, &["motion", "stop"]);
    assert!(
        text(&o).contains(&format!("stopping {job}")),
        "{}",
        text(&o)
    );
    let stopped = rt.block_on(first).unwrap().unwrap();
    match &stopped.end {
        MoveEnd::Stopped(why) => assert!(why.contains("stopped ("), "{why}"),
        other => panic!("the move was not stopped: {other:?}"),
    }
    assert!(wait_until(Duration::from_secs(10), || valves_free(&cfg)));

    // The solver gone mid-move: the move stops saying so; the service stays up.
    let mut moving = rt.spawn({
        let s = s.clone();
        async move { ask_move(&s, &long_move([10.0, -60.0, -370.0])).await }
    });
    rt.block_on(first_step(&progress, &mut moving));
    drop(solver);
    let r = rt.block_on(moving).unwrap().unwrap();
    match &r.end {
        MoveEnd::Stopped(why) => assert!(why.contains("solver"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert!(rt.block_on(info(&s)).last.len() >= 3, "the service answers");
    solver = spawn_service(&cfg, &["paul-solver"], &d.join("solver2.log"));
    wait_alive(&cfg, 4);

    // The gateway gone mid-move: stopped, naming it; the service stays up.
    let mut moving = rt.spawn({
        let s = s.clone();
        async move { ask_move(&s, &long_move([10.0, -60.0, -370.0])).await }
    });
    rt.block_on(first_step(&progress, &mut moving));
    drop(valves);
    let r = rt.block_on(moving).unwrap().unwrap();
    match &r.end {
        MoveEnd::Stopped(why) => assert!(why.contains("paul-valves"), "{why}"),
        other => panic!("{other:?}"),
    }
    assert!(rt.block_on(info(&s)).running.is_none());
    valves = spawn_service(&cfg, &["paul-valves"], &d.join("valves2.log"));
    wait_alive(&cfg, 4);

    // The motion service SIGKILLed mid-move: the valves are free again
    // within a few seconds (its hold lapses), and the gateway answers.
    let mut moving = rt.spawn({
        let s = s.clone();
        async move { ask_move(&s, &long_move([10.0, -60.0, -370.0])).await }
    });
    rt.block_on(first_step(&progress, &mut moving));
    let refused = ctl(
        &cfg,
        &["valves", "set", "0", "0", "0", "0", "0", "0", "0", "0", "0"],
    );
    assert!(!refused.status.success(), "the move holds the valves");
    assert!(text(&refused).contains("motion"), "{}", text(&refused));
    drop(motion);
    let killed = Instant::now();
    assert!(
        wait_until(Duration::from_secs(10), || valves_free(&cfg)),
        "the valves were not freed within 10 s of the motion service's death"
    );
    println!(
        "motion SIGKILLed mid-move: valves free after {:.1} s",
        killed.elapsed().as_secs_f64()
    );
    assert!(killed.elapsed() < Duration::from_secs(8));
    let _ = rt.block_on(moving);
    let state = ctl(&cfg, &["valves", "state", "--json"]);
    assert!(serde_json::from_slice::<ValveState>(&state.stdout).is_ok());
    motion = spawn_service(&cfg, &["paul-motion"], &d.join("motion2.log"));
    wait_alive(&cfg, 4);
    drop((motion, valves, solver));
}

fn start_campaign(cfg: &Path, out: &Path) -> Output {
    ctl(
        cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "40",
            "--t-max-ms",
            "800",
            "--seed",
            "4",
            "--out",
            out.to_str().unwrap(),
            "--pose-source",
            "truth",
        ],
    )
}

#[test]
fn a_move_and_a_campaign_never_drive_the_valves_together() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 4.0);
    let _sim = spawn_service(&cfg, &["paul-sim"], &d.join("sim.log"));
    let _valves = spawn_service(&cfg, &["paul-valves"], &d.join("valves.log"));
    let _solver = spawn_service(&cfg, &["paul-solver"], &d.join("solver.log"));
    let _motion = spawn_service(&cfg, &["paul-motion"], &d.join("motion.log"));
    let _recorder = spawn_service(&cfg, &["paul-recorder"], &d.join("recorder.log"));
    wait_alive(&cfg, 5);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let s = rt.block_on(session(&cfg));

    // A campaign runs: a move is refused, naming the campaign.
    let o = start_campaign(&cfg, &d.join("a.mcap"));
    assert!(o.status.success(), "{}", text(&o));
    let e = rt
        .block_on(ask_move(&s, &long_move([10.0, -60.0, -370.0])))
        .unwrap_err();
    let r = e.reply().unwrap_or_else(|| panic!("{e}"));
    assert_eq!(r.error, ErrorKind::Busy, "{r}");
    assert!(r.detail.contains("campaign"), "{}", r.detail);
    let o = ctl(
        &cfg,
        &[
            "move",
            "--position",
            "10,-60,-370",
            "--pose-source",
            "truth",
        ],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("held by campaign"), "{}", text(&o));
    let o = ctl(&cfg, &["campaign", "stop"]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(
        wait_until(Duration::from_secs(30), || valves_free(&cfg)),
        "the campaign's hold outlived it"
    );

    // A move runs: a campaign is refused, naming the move.
    let progress = rt
        .block_on(async { s.declare_subscriber("paul/motion/progress").await })
        .unwrap();
    let mut moving = rt.spawn({
        let s = s.clone();
        async move { ask_move(&s, &long_move([10.0, -60.0, -370.0])).await }
    });
    rt.block_on(first_step(&progress, &mut moving));
    let o = start_campaign(&cfg, &d.join("b.mcap"));
    let said = text(&o);
    assert!(!o.status.success(), "{said}");
    assert!(said.contains("held by motion"), "{said}");
    assert!(said.contains("move to 10.0, -60.0, -370.0"), "{said}");
    rt.block_on(async { s.put("paul/motion/stop", "test").await })
        .unwrap();
    let r = rt.block_on(moving).unwrap().unwrap();
    assert!(matches!(r.end, MoveEnd::Stopped(_)), "{r:?}");
}
