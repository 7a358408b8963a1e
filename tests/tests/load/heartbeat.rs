//! The bench's heartbeat watchdog on the simulated rig, as processes: the
//! gateway SIGKILLed in the middle of an inflation has the bench venting
//! within 250 ms (measured on `<ns>/sim/truth`, three times, at real time
//! and at 50×); a busy CPU
//! (four spinning processes) trips nothing at real time over 20 s of
//! commands, nor in a 10-minute-of-rig-time campaign at 50× real time
//! (watched on every `<ns>/valves/state`).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::{Command, Output, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use paul_common::msg::{SimTruth, ValveState};
use paul_integration::*;

/// The fault text of a heartbeat trip in `<ns>/valves/state`.
const HEARTBEAT_LOST: &str = "heartbeat lost";

fn ok(out: Output) -> serde_json::Value {
    assert!(out.status.success(), "{out:?}");
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {out:?}"))
}

/// Spinning processes that keep the CPU busy for as long as they live
/// (SIGKILLed when dropped).
struct Busy {
    _spinning: Vec<Guard>,
}

fn busy(n: usize) -> Busy {
    Busy {
        _spinning: (0..n)
            .map(|_| {
                Guard(
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .stdin(Stdio::null())
                        .stdout(Stdio::null())
                        .stderr(Stdio::null())
                        .spawn()
                        .unwrap(),
                )
            })
            .collect(),
    }
}

/// What the valve states seen so far say.
#[derive(Debug, Default)]
struct Seen {
    states: usize,
    /// States with a latched fault.
    latched: usize,
    /// Times the bench went from unlatched to latched.
    trips: usize,
    /// Every fault text seen, latched or in the recent faults.
    faults: BTreeSet<String>,
    /// States not connected after the first connected one.
    disconnected: usize,
    was_connected: bool,
    was_latched: bool,
    last: Option<ValveState>,
}

impl Seen {
    fn note(&mut self, s: ValveState) {
        self.states += 1;
        let latched = s.latched_fault.is_some();
        if latched {
            self.latched += 1;
            if !self.was_latched {
                self.trips += 1;
            }
        }
        self.was_latched = latched;
        self.faults.extend(s.latched_fault.iter().cloned());
        self.faults.extend(s.faults.iter().cloned());
        if s.connected {
            self.was_connected = true;
        } else if self.was_connected {
            self.disconnected += 1;
        }
        self.last = Some(s);
    }

    fn heartbeat_lost(&self) -> bool {
        self.faults.contains(HEARTBEAT_LOST)
    }
}

/// A simulated rig: `paul-sim` and `paul-valves` (and the recorder when
/// asked), a zenoh session of the test's own watching `<ns>/sim/truth` and
/// `<ns>/valves/state`.
struct Rig {
    dir: tempfile::TempDir,
    cfg: PathBuf,
    valves: Option<Guard>,
    others: Vec<Guard>,
    seen: Arc<Mutex<Seen>>,
    truth: mpsc::Receiver<SimTruth>,
    session: Option<zenoh::Session>,
    rt: Option<tokio::runtime::Runtime>,
}

impl Rig {
    fn start(time_scale: f64, recorder: bool) -> Rig {
        let dir = tempfile::tempdir().unwrap();
        let cfg = scaled_config(dir.path(), time_scale);
        let mut others = vec![spawn_service(
            &cfg,
            &["paul-sim"],
            &dir.path().join("sim.log"),
        )];
        if recorder {
            others.push(spawn_service(
                &cfg,
                &["paul-recorder"],
                &dir.path().join("recorder.log"),
            ));
        }
        let rt = tokio::runtime::Runtime::new().unwrap();
        let seen = Arc::new(Mutex::new(Seen::default()));
        let (tx, truth) = mpsc::channel();
        let loaded = paul_common::RigConfig::load(&cfg).unwrap();
        let seen_w = seen.clone();
        let session = rt.block_on(async {
            let session = paul_common::session::open(
                &loaded,
                paul_common::session::Participant::Tool,
                &Default::default(),
            )
            .await
            .unwrap();
            let keys = paul_common::Keys::new(loaded.rig.rig.namespace.clone());
            let states = session
                .declare_subscriber(keys.valves_state())
                .await
                .unwrap();
            let truths = session.declare_subscriber(keys.sim_truth()).await.unwrap();
            tokio::spawn(async move {
                while let Ok(s) = states.recv_async().await {
                    if let Ok(v) = serde_json::from_slice::<ValveState>(&s.payload().to_bytes()) {
                        seen_w.lock().unwrap().note(v);
                    }
                }
            });
            tokio::spawn(async move {
                while let Ok(s) = truths.recv_async().await {
                    if let Ok(t) = serde_json::from_slice::<SimTruth>(&s.payload().to_bytes()) {
                        if tx.send(t).is_err() {
                            break;
                        }
                    }
                }
            });
            session
        });
        let mut rig = Rig {
            dir,
            cfg,
            valves: None,
            others,
            seen,
            truth,
            session: Some(session),
            rt: Some(rt),
        };
        rig.start_gateway();
        rig
    }

    fn start_gateway(&mut self) {
        let log = self.dir.path().join("valves.log");
        // Appended to, so a restarted gateway keeps its predecessor's log.
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap();
        self.valves = Some(Guard(
            Command::new(bin("paul-valves"))
                .arg("--config")
                .arg(&self.cfg)
                .stdout(Stdio::from(file.try_clone().unwrap()))
                .stderr(Stdio::from(file))
                .spawn()
                .unwrap(),
        ));
    }

    fn seen<T>(&self, f: impl FnOnce(&Seen) -> T) -> T {
        f(&self.seen.lock().unwrap())
    }

    /// Waits for a valve state published from now on by a connected
    /// gateway; returns it.
    fn wait_connected(&self) -> ValveState {
        let since_ns = paul_common::now_ns();
        let got = wait_for(Duration::from_secs(30), POLL, || {
            self.seen(|s| {
                s.last
                    .clone()
                    .filter(|v| v.connected && v.stamp_ns > since_ns)
            })
        });
        got.unwrap_or_else(|| panic!("the gateway never connected\n{}", self.logs()))
    }

    /// The next truth sample, waiting up to `within`.
    fn next_truth(&self, within: Duration) -> SimTruth {
        self.truth
            .recv_timeout(within)
            .unwrap_or_else(|e| panic!("no truth within {within:?} ({e})\n{}", self.logs()))
    }

    fn drain_truth(&self) {
        while self.truth.try_recv().is_ok() {}
    }

    fn logs(&self) -> String {
        ["sim", "valves", "recorder"]
            .iter()
            .map(|s| {
                let text = std::fs::read_to_string(self.dir.path().join(format!("{s}.log")))
                    .unwrap_or_default();
                let tail: Vec<&str> = text.lines().rev().take(20).collect();
                let tail: Vec<&str> = tail.into_iter().rev().collect();
                format!("--- {s}:\n{}\n", tail.join("\n"))
            })
            .collect()
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        // The services go first (their guards), then the session, then its
        // runtime.
        self.valves = None;
        self.others.clear();
        if let (Some(session), Some(rt)) = (self.session.take(), self.rt.take()) {
            let _ = rt.block_on(async { session.close().await });
            rt.shutdown_timeout(Duration::from_secs(2));
        }
    }
}

/// Kills the gateway at `fills[ch]` ≥ 200 ms-eq of a 900 ms inflation, and
/// returns the time from the kill to the first truth sample whose fill of
/// `ch` is below the one before it, in ms.
fn kill_mid_inflation(rig: &mut Rig, ch: usize) -> f64 {
    let cfg = rig.cfg.clone();
    let inflating = Guard(
        Command::new(bin("paulctl"))
            .args(["valves", "inflate", &ch.to_string(), "900", "--config"])
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    rig.drain_truth();
    let deadline = Instant::now() + Duration::from_secs(20);
    loop {
        let t = rig.next_truth(Duration::from_secs(5));
        if t.fills_ms[ch] >= 200.0 {
            break;
        }
        assert!(
            Instant::now() < deadline,
            "channel {ch} never filled: {:?}\n{}",
            t.fills_ms,
            rig.logs()
        );
    }
    let kill_ns = paul_common::now_ns();
    let mut valves = rig.valves.take().unwrap();
    valves.0.kill().unwrap();
    let _ = valves.0.wait();
    drop(inflating);
    let mut prev = f64::NAN;
    let deadline = Instant::now() + Duration::from_secs(5);
    loop {
        let t = rig.next_truth(Duration::from_secs(5));
        let fill = t.fills_ms[ch];
        if t.stamp_ns > kill_ns && fill < prev {
            return (t.stamp_ns - kill_ns) as f64 * 1e-6;
        }
        prev = fill;
        assert!(
            Instant::now() < deadline,
            "channel {ch} still not venting 5 s after the kill: fill {fill}\n{}",
            rig.logs()
        );
    }
}

/// The gateway SIGKILLed mid-inflation three times on a rig at
/// `time_scale`: the bench vents within 250 ms of real time of each kill,
/// and says why to the next gateway.
fn killed_gateways_are_vented_within_250_ms(time_scale: f64) {
    let mut rig = Rig::start(time_scale, false);
    let mut figures = Vec::new();
    for (round, ch) in [0usize, 3, 6].into_iter().enumerate() {
        let state = rig.wait_connected();
        if round > 0 {
            assert_eq!(
                state.latched_fault.as_deref(),
                Some(HEARTBEAT_LOST),
                "the bench latched the heartbeat loss: {state:?}"
            );
        }
        if state.latched_fault.is_some() {
            ok(paulctl(
                &rig.cfg,
                &["valves", "rearm", "--json"],
                Duration::from_secs(30),
            ));
        }
        let fall_ms = kill_mid_inflation(&mut rig, ch);
        println!("FIGURES {time_scale}x: gateway SIGKILLed mid-inflation of channel {ch}: fill falling {fall_ms:.0} ms after the kill");
        figures.push(fall_ms);
        rig.start_gateway();
    }
    rig.wait_connected();
    println!("FIGURES {time_scale}x: kill to falling fill, ms: {figures:.0?}");
    assert!(
        figures.iter().all(|&ms| ms <= 250.0),
        "the bench vents within 250 ms of the host's death: {figures:?} ms\n{}",
        rig.logs()
    );
}

/// At real time: the heartbeat timeout (150 ms) and the flow's fall.
#[test]
fn a_gateway_killed_mid_inflation_has_the_bench_venting_within_250_ms() {
    let _alone = crate::alone();
    killed_gateways_are_vented_within_250_ms(1.0);
}

/// At 50× real time too: the bench waits for a late gateway only while it
/// holds the line, and a killed one does not.
#[test]
fn a_gateway_killed_at_50x_has_the_bench_venting_within_250_ms() {
    let _alone = crate::alone();
    killed_gateways_are_vented_within_250_ms(50.0);
}

/// At real time beside four spinning processes: 20 s of valve commands
/// with no latched fault in any valve state.
#[test]
fn a_busy_cpu_trips_no_heartbeat_at_real_time() {
    let _alone = crate::alone();
    let rig = Rig::start(1.0, false);
    let state = rig.wait_connected();
    assert_eq!(state.latched_fault, None, "{state:?}");
    let before = rig.seen(|s| s.states);
    let load = busy(4);
    let t0 = Instant::now();
    let mut commands = 0;
    let moves: [[u32; 9]; 3] = [
        [200, 0, 150, 0, 0, 0, 0, 0, 100],
        [0, 120, 0, 180, 0, 90, 0, 0, 0],
        [0; 9],
    ];
    while t0.elapsed() < Duration::from_secs(20) {
        let times = moves[commands % moves.len()].map(|t| t.to_string());
        let mut args = vec!["valves", "set"];
        args.extend(times.iter().map(String::as_str));
        args.push("--json");
        let out = paulctl(&rig.cfg, &args, Duration::from_secs(30));
        assert!(
            out.status.success(),
            "command {commands} refused after {:.1} s: {out:?}\n{:?}\n{}",
            t0.elapsed().as_secs_f64(),
            rig.seen(|s| s.last.clone()),
            rig.logs()
        );
        commands += 1;
    }
    drop(load);
    let (states, trips, latched, disconnected, faults) = rig.seen(|s| {
        (
            s.states - before,
            s.trips,
            s.latched,
            s.disconnected,
            s.faults.clone(),
        )
    });
    println!(
        "FIGURES real time beside 4 spinning processes, {:.1} s: {commands} commands, {states} valve states, {trips} trips, {latched} latched states, {disconnected} disconnected, faults {faults:?}",
        t0.elapsed().as_secs_f64()
    );
    assert!(states >= 50, "valve states kept coming: {states}");
    assert_eq!(
        (trips, latched),
        (0, 0),
        "no latched fault: {faults:?}\n{}",
        rig.logs()
    );
    assert!(faults.is_empty(), "no fault at all: {faults:?}");
    assert_eq!(disconnected, 0, "the link stayed up");
}

/// Samples of the campaign at 50×: over 10 minutes of rig time (60 took
/// 505–975 rig-s here, as the protocol got faster and the machine busier).
const CAMPAIGN_SAMPLES: u64 = 90;

/// At 50× real time beside four spinning processes: a campaign of 10
/// minutes of rig time goes through every sample (a sample whose pose did
/// not settle is discarded by the recorder, and said why), and no valve
/// state ever shows a heartbeat loss.
#[test]
fn a_campaign_at_50x_beside_a_busy_cpu_trips_no_heartbeat() {
    let _alone = crate::alone();
    let rig = Rig::start(50.0, true);
    let state = rig.wait_connected();
    assert_eq!(state.latched_fault, None, "{state:?}");
    let load = busy(4);
    let out = rig.dir.path().join("c.mcap");
    let t0 = Instant::now();
    let run = paulctl(
        &rig.cfg,
        &[
            "campaign",
            "start",
            "--samples",
            &CAMPAIGN_SAMPLES.to_string(),
            "--t-max-ms",
            "1000",
            "--seed",
            "3",
            "--out",
            out.to_str().unwrap(),
            "--pose-source",
            "truth",
            "--follow",
        ],
        Duration::from_secs(600),
    );
    let wall_s = t0.elapsed().as_secs_f64();
    drop(load);
    let (states, trips, latched, disconnected, faults, heartbeat_lost) = rig.seen(|s| {
        (
            s.states,
            s.trips,
            s.latched,
            s.disconnected,
            s.faults.clone(),
            s.heartbeat_lost(),
        )
    });
    assert!(
        run.status.success(),
        "{run:?}\nfaults {faults:?}\n{}",
        rig.logs()
    );
    let p = ok(paulctl(
        &rig.cfg,
        &["campaign", "status", "--json"],
        Duration::from_secs(30),
    ));
    let rig_s = p["rig_s"].as_f64().unwrap();
    println!(
        "FIGURES 50x campaign beside 4 spinning processes: {} of {CAMPAIGN_SAMPLES} samples, {} discarded, rig {rig_s:.0} s in {wall_s:.1} s wall, {states} valve states, {trips} trips, {latched} latched states, {disconnected} disconnected, faults {faults:?}",
        p["recorded"], p["failures"]
    );
    let recorder_log =
        std::fs::read_to_string(rig.dir.path().join("recorder.log")).unwrap_or_default();
    let discarded: Vec<&str> = recorder_log
        .lines()
        .filter(|l| l.contains("discarded:"))
        .collect();
    println!("discarded: {discarded:?}");
    assert_eq!(p["state"], "done", "{p}");
    let recorded = p["recorded"].as_u64().unwrap();
    let failures = p["failures"].as_u64().unwrap();
    assert_eq!(
        recorded + failures,
        CAMPAIGN_SAMPLES,
        "every sample done: {p}"
    );
    // A simulator starved by the spinning processes may leave a settle
    // window without poses ("still moving inf mm"): the recorder discards
    // that sample, honestly; what this test is about is that nothing trips.
    assert!(
        failures <= CAMPAIGN_SAMPLES / 2,
        "most samples measured: {discarded:?}"
    );
    assert!(
        discarded
            .iter()
            .all(|l| !l.contains("latched") && !l.contains(HEARTBEAT_LOST)),
        "{discarded:?}"
    );
    assert!(rig_s >= 540.0, "about 10 minutes of rig time: {rig_s} s");
    assert!(states >= 20, "valve states kept coming: {states}");
    assert!(
        !heartbeat_lost && trips == 0 && latched == 0,
        "no heartbeat lost: {trips} trips, faults {faults:?}\n{}",
        rig.logs()
    );
}
