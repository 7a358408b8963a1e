//! `paulctl move` and `paulctl path`, clients of `paul-motion`, on the
//! simulated rig without cameras
//! (`--pose-source truth`): a closed-loop move lands near its target, by the
//! truth; an unreachable target is refused with the nearest reachable pose
//! and nothing is driven; a path file with a malformed line is refused,
//! naming the line, before anything moves; a move that needs the cameras
//! says which service is missing; a move whose pose stream stops (the
//! simulated rig frozen) stops where it is and says why; and an experiment
//! asked of a rig without a triangulator, with one camera, or with no dataset
//! says so before anything moves.

use std::path::Path;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

use paul_common::geometry::distance_mm;
use paul_common::msg::{MoveEnd, MoveReport, SimTruth, ValveState};
use paul_integration::*;

fn paulctl(cfg: &Path, args: &[&str]) -> Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        Duration::from_secs(240),
    )
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// The gateway's current times (what a `set` would move from).
fn times(cfg: &Path) -> Vec<f64> {
    let o = paulctl(cfg, &["valves", "state", "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    serde_json::from_slice::<ValveState>(&o.stdout)
        .unwrap()
        .times_ms
}

#[test]
fn moves_land_where_they_say_and_bad_targets_move_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let sim = spawn_service(&cfg, &["paul-sim"], &dir.path().join("sim.log"));
    let _valves = spawn_service(&cfg, &["paul-valves"], &dir.path().join("valves.log"));
    let _solver = spawn_service(&cfg, &["paul-solver"], &dir.path().join("solver.log"));
    let _motion = spawn_service(&cfg, &["paul-motion"], &dir.path().join("motion.log"));
    let started = Instant::now();
    while !text(&paulctl(&cfg, &["status"])).contains("4 alive") {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the rig did not come up"
        );
    }

    // Closed loop on the truth: within a few mm, and the arm is where it says.
    let o = paulctl(
        &cfg,
        &[
            "move",
            "--position",
            "10,-60,-370",
            "--closed-loop",
            "--pose-source",
            "truth",
            "--json",
        ],
    );
    assert!(o.status.success(), "{}", text(&o));
    let r: MoveReport = serde_json::from_slice(&o.stdout).unwrap();
    let last = r.last().unwrap();
    println!(
        "closed loop: open loop {:.2} mm, after {} corrections {:.2} mm ({:?})",
        r.open_loop().unwrap().error_mm,
        r.corrections(),
        last.error_mm,
        r.end
    );
    assert!(r.corrections() <= 4);
    assert!(last.error_mm <= 3.0, "{r:?}");
    let truth: SimTruth = serde_json::from_slice(&paulctl(&cfg, &["sim", "truth"]).stdout).unwrap();
    assert!(distance_mm(truth.position_mm, last.reached.position_mm) < 1.0);
    let before = times(&cfg);
    assert_eq!(
        before, last.times_ms,
        "the gateway is at the last step's times"
    );

    // Out of reach: said so, with the nearest reachable pose; nothing driven.
    let o = paulctl(
        &cfg,
        &[
            "move",
            "--position",
            "400,0,-100",
            "--pose-source",
            "truth",
            "--json",
        ],
    );
    assert!(!o.status.success(), "{}", text(&o));
    let r: MoveReport = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r.end, MoveEnd::Unreachable);
    assert!(r.steps.is_empty() && r.predicted_error_mm > 50.0, "{r:?}");
    let o = paulctl(
        &cfg,
        &["move", "--position", "400,0,-100", "--pose-source", "truth"],
    );
    assert!(
        text(&o).contains("unreachable: the nearest reachable pose is"),
        "{}",
        text(&o)
    );
    assert_eq!(times(&cfg), before, "an unreachable target drives nothing");

    // A path file with a malformed line: refused before anything moves.
    let file = dir.path().join("path.csv");
    std::fs::write(&file, "x,y,z\n30,20,-375\n40,thirty,-372\n").unwrap();
    let o = paulctl(
        &cfg,
        &["path", file.to_str().unwrap(), "--pose-source", "truth"],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("line 3"), "{}", text(&o));
    assert_eq!(times(&cfg), before, "a bad path file drives nothing");

    // The cameras' poses asked for, with no triangulator running.
    let o = paulctl(&cfg, &["move", "--position", "10,-60,-370"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("paul-triangulator is not running"),
        "{}",
        text(&o)
    );
    assert_eq!(times(&cfg), before);

    // The pose stream lost in the middle of a closed-loop move (the
    // simulated rig frozen): the move stops and says why, then the rig
    // carries on once it runs again.
    let pid = nix::unistd::Pid::from_raw(sim.0.id() as i32);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let loaded = paul_common::RigConfig::load(&cfg).unwrap();
    let session = rt
        .block_on(paul_common::session::open(
            &loaded,
            paul_common::session::Participant::Tool,
            &Default::default(),
        ))
        .unwrap();
    let progress = rt
        .block_on(async { session.declare_subscriber("paul/motion/progress").await })
        .unwrap();
    let mover = std::thread::spawn({
        let cfg = cfg.clone();
        move || {
            paulctl(
                &cfg,
                &[
                    "move",
                    "--position",
                    "30,20,-375",
                    "--closed-loop",
                    // A tolerance no landing meets: it corrects until stopped.
                    "--tol-mm",
                    "0.01",
                    "--pose-source",
                    "truth",
                    "--wait-s",
                    "2",
                ],
            )
        }
    });
    // The first step measured: the move is in flight.
    rt.block_on(async {
        tokio::time::timeout(Duration::from_secs(60), progress.recv_async()).await
    })
    .expect("no step on paul/motion/progress")
    .unwrap();
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGSTOP).unwrap();
    let o = mover.join().unwrap();
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGCONT).unwrap();
    assert!(!o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("stopped: "), "{}", text(&o));
    println!(
        "frozen rig: {}",
        text(&o).lines().find(|l| l.contains("stopped")).unwrap()
    );

    // Experiments asked of a rig that lacks what they need: said at once.
    let before = times(&cfg);
    let out = dir.path().join("reports");
    let o = paulctl(
        &cfg,
        &["experiment", "--out", out.to_str().unwrap(), "ik-plane"],
    );
    assert!(!o.status.success());
    assert!(
        text(&o).contains("paul-triangulator is not running"),
        "{}",
        text(&o)
    );
    let missing = dir.path().join("missing.mcap");
    let o = paulctl(
        &cfg,
        &[
            "experiment",
            "--out",
            out.to_str().unwrap(),
            "workspace",
            "--dataset",
            missing.to_str().unwrap(),
        ],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("does not exist"), "{}", text(&o));
    // One camera of two: the cameras' poses cannot be made.
    let _tri = spawn_service(&cfg, &["paul-triangulator"], &dir.path().join("tri.log"));
    let _cam = spawn_service(
        &cfg,
        &["paul-camera", "--camera", "cam0"],
        &dir.path().join("cam0.log"),
    );
    let started = Instant::now();
    while !text(&paulctl(&cfg, &["status"])).contains("6 alive") {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "triangulator and cam0 not up"
        );
    }
    let o = paulctl(
        &cfg,
        &["experiment", "--out", out.to_str().unwrap(), "ik-plane"],
    );
    assert!(!o.status.success());
    assert!(text(&o).contains("at least 2 cameras"), "{}", text(&o));
    assert_eq!(times(&cfg), before, "nothing driven");
}
