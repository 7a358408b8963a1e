//! One rig on three "hosts": network namespaces on a bridge, made by this
//! test as root (skipped, loudly, where they cannot be made). The rig PC
//! runs zenohd, the simulated rig and the valve gateway; the vision PC the
//! two cameras and the triangulator; the lab PC the solver, the recorder, the
//! motion service and paulctl. Every service is a client of the router over TLS, signed in as
//! its own user, under the shipped access-control table (`paulctl router
//! config`). The test process joins the bridge as a fourth host to watch the
//! truth. Checks: the rig comes up across hosts; who may do what (the
//! unauthenticated, the viewer, another rig's operator are refused the
//! valves and the truth shows the bench never moved; the viewer reads
//! poses); a campaign survives a router restart and the lab PC's link
//! dropped for 3 s; the rig PC cut off in the middle of a move inflates
//! nothing more and the gateway's state is right when the link returns.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use paul_common::msg::{
    BeaconPose, IkReply, SimTruth, SolverInfo, ValveCommand, ValveReply, ValveState,
};
use paul_common::msg::{CampaignProgress, CampaignState};
use paul_common::msg::{MoveReport, MoveRequest, MoveTarget, Steering};
use paul_common::query::query;
use paul_common::session::{Participant, ZenohArgs};
use paul_common::LoadedConfig;
use paul_integration::netns::Lab;
use paul_integration::*;

/// The services and the host each runs on (cameras: one process each).
const PLACEMENT: &[(&str, &str, &[&str])] = &[
    ("rig", "sim", &[]),
    ("rig", "valves", &[]),
    ("vision", "camera", &["--camera", "cam0"]),
    ("vision", "camera", &["--camera", "cam1"]),
    ("vision", "triangulator", &[]),
    ("lab", "solver", &[]),
    ("lab", "recorder", &[]),
    ("lab", "motion", &[]),
];

/// The liveliness of the rig: every service seen (cameras once each).
const ALIVE: &[&str] = &[
    "sim",
    "valves",
    "camera",
    "triangulator",
    "solver",
    "recorder",
    "motion",
];

struct Rig {
    // Dropped first: every process before the namespaces go.
    router: Option<Guard>,
    services: Vec<(String, Guard)>,
    lab: Lab,
    dir: tempfile::TempDir,
    cfg: PathBuf,
}

impl Drop for Rig {
    fn drop(&mut self) {
        self.router = None;
        self.services.clear();
    }
}

impl Rig {
    fn d(&self) -> &Path {
        self.dir.path()
    }

    fn cred(&self, user: &str) -> PathBuf {
        self.d().join(format!("{user}.cred"))
    }

    fn spawn(&self, host: &str, program: &Path, args: &[String], log: &str) -> Guard {
        let log = std::fs::File::create(self.d().join(log)).unwrap();
        Guard(
            self.lab
                .command(host, program)
                .args(args)
                .stdout(Stdio::from(log.try_clone().unwrap()))
                .stderr(Stdio::from(log))
                .spawn()
                .unwrap(),
        )
    }

    fn start_router(&mut self) {
        let zenohd = paul_ctl::up::find_zenohd(&bin_dir()).expect("zenohd: run scripts/setup.sh");
        let args = vec![
            "-c".to_string(),
            self.d().join("router.json5").display().to_string(),
        ];
        let n = std::fs::read_dir(self.d()).unwrap().count();
        self.router = Some(self.spawn("rig", &zenohd, &args, &format!("router-{n}.log")));
    }

    fn start_services(&mut self) {
        for (host, service, extra) in PLACEMENT {
            let mut args = vec![
                "--config".to_string(),
                self.cfg.display().to_string(),
                "--zenoh-credentials".to_string(),
                self.cred(&format!("{service}@paul")).display().to_string(),
            ];
            args.extend(extra.iter().map(|s| s.to_string()));
            let label = format!(
                "{service}{}",
                extra.last().map(|c| format!("-{c}")).unwrap_or_default()
            );
            let g = self.spawn(
                host,
                &bin(&format!("paul-{service}")),
                &args,
                &format!("{label}.log"),
            );
            self.services.push((label, g));
        }
    }

    /// `paulctl` on the lab PC as `user` (no credentials: `None`).
    fn paulctl(&self, user: Option<&str>, args: &[&str], limit: Duration) -> Output {
        let mut c = self.lab.command("lab", &bin("paulctl"));
        c.args(args).arg("--config").arg(&self.cfg);
        c.env_remove(paul_common::credentials::ENV_FILE);
        if let Some(u) = user {
            c.arg("--zenoh-credentials").arg(self.cred(u));
        }
        run_with_timeout(&mut c, limit)
    }

    fn logs(&self) -> String {
        let mut s = String::new();
        let mut files: Vec<_> = std::fs::read_dir(self.d())
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "log"))
            .collect();
        files.sort();
        for f in files {
            let text = std::fs::read_to_string(&f).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(15).collect();
            s.push_str(&format!("--- {}\n", f.display()));
            for l in tail.iter().rev() {
                s.push_str(l);
                s.push('\n');
            }
        }
        s
    }

    /// Every process still running (a crash is a failure of its own).
    fn assert_none_died(&mut self) {
        use std::os::unix::process::ExitStatusExt as _;
        for (label, g) in &mut self.services {
            let exited = g.0.try_wait().unwrap();
            if exited.and_then(|e| e.signal()) == Some(SIGSEGV) {
                panic!("{label} {DIED_OF_SIGSEGV}");
            }
            assert!(exited.is_none(), "{label} exited: {exited:?}");
        }
    }
}

/// What the watching host sees: the latest truth, valve state, poses and
/// campaign progress, and who is alive.
#[derive(Default)]
struct Seen {
    truth: Option<(Instant, SimTruth)>,
    state: Option<(Instant, ValveState)>,
    poses: usize,
    progress: Option<CampaignProgress>,
    alive: std::collections::BTreeSet<String>,
}

type Shared = Arc<Mutex<Seen>>;

/// Whether the latest valve state seen holds `test`.
fn state_is(seen: &Shared, test: impl Fn(&ValveState) -> bool) -> bool {
    seen.lock()
        .unwrap()
        .state
        .as_ref()
        .is_some_and(|(_, s)| test(s))
}

fn setup() -> Option<Rig> {
    let mut lab = match Lab::new(&["rig", "vision", "lab"]) {
        Ok(l) => l,
        Err(why) => {
            eprintln!(
                "\n\n*** SKIPPED the multi-host test: cannot make network namespaces here ({why}); \
                 it needs root and iproute2 (CI runs it as root) ***\n"
            );
            return None;
        }
    };
    lab.join().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let router_ip = lab.host("rig").ip.clone();

    // Certificates, passwords and the router config, as deploy/README.md says.
    let certs = d.join("certs");
    let made = Command::new(root().join("deploy/zenoh/make-certs.sh"))
        .arg("-o")
        .arg(&certs)
        .arg(&router_ip)
        .output()
        .unwrap();
    assert!(made.status.success(), "make-certs: {}", output_text(&made));
    let ctl = |args: &[&str]| {
        let o = Command::new(bin("paulctl")).args(args).output().unwrap();
        assert!(o.status.success(), "paulctl {args:?}: {}", output_text(&o));
    };
    let ds = d.display().to_string();
    ctl(&[
        "router",
        "passwords",
        "--namespace",
        "paul",
        "--namespace",
        "lab2",
        "--dir",
        &ds,
    ]);
    let dict = d.join("users.txt").display().to_string();
    let listen = format!("tls/{router_ip}:7447");
    let certs_s = certs.display().to_string();
    let router_cfg = d.join("router.json5").display().to_string();
    ctl(&[
        "router",
        "config",
        "--namespace",
        "paul",
        "--namespace",
        "lab2",
        "--listen",
        &listen,
        "--certs",
        &certs_s,
        "--dictionary",
        &dict,
        "--out",
        &router_cfg,
    ]);
    ctl(&[
        "router",
        "check",
        &router_cfg,
        "--namespace",
        "paul",
        "--namespace",
        "lab2",
    ]);

    // The rig file: every service a client of the router, over TLS.
    std::fs::write(
        d.join("client.json5"),
        format!(
            "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
            certs.join("ca.pem").display().to_string()
        ),
    )
    .unwrap();
    let cfg = client_config(d, &listen, Some(&d.join("client.json5")));
    Some(Rig {
        router: None,
        services: Vec::new(),
        lab,
        dir,
        cfg,
    })
}

/// Subscribes to `key`, handing each message that parses as `T` to `keep`.
async fn follow<T: serde::de::DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    seen: &Shared,
    keep: impl Fn(&mut Seen, T) + Send + Sync + 'static,
) {
    let seen = seen.clone();
    session
        .declare_subscriber(key)
        .callback(move |smp| {
            if let Ok(v) = serde_json::from_slice::<T>(&smp.payload().to_bytes()) {
                keep(&mut seen.lock().unwrap(), v);
            }
        })
        .background()
        .await
        .unwrap();
}

/// Opens the watching host's session as `user` and follows the rig.
async fn watch(rig: &Rig, user: &str, seen: Shared) -> zenoh::Session {
    let loaded = LoadedConfig {
        path: rig.cfg.clone(),
        rig: paul_common::RigConfig::from_toml(&std::fs::read_to_string(&rig.cfg).unwrap())
            .unwrap(),
    };
    let args = ZenohArgs {
        zenoh_credentials: Some(rig.cred(user)),
        ..ZenohArgs::default()
    };
    let session = paul_common::session::open(&loaded, Participant::Service("observer"), &args)
        .await
        .unwrap();
    let keys = paul_common::Keys::default();
    follow(&session, &keys.sim_truth(), &seen, |g, t: SimTruth| {
        g.truth = Some((Instant::now(), t));
    })
    .await;
    follow(&session, &keys.valves_state(), &seen, |g, v: ValveState| {
        g.state = Some((Instant::now(), v));
    })
    .await;
    follow(&session, &keys.beacon_pose(), &seen, |g, p: BeaconPose| {
        g.poses += usize::from(p.valid);
    })
    .await;
    follow(
        &session,
        &keys.recorder_progress(),
        &seen,
        |g, p: CampaignProgress| {
            g.progress = Some(p);
        },
    )
    .await;
    let s = seen;
    let k2 = keys.clone();
    session
        .liveliness()
        .declare_subscriber(keys.alive_all())
        .history(true)
        .callback(move |smp| {
            if let Some((service, _)) = k2.parse_alive(smp.key_expr().as_str()) {
                let mut g = s.lock().unwrap();
                match smp.kind() {
                    zenoh::sample::SampleKind::Put => {
                        g.alive.insert(service);
                    }
                    zenoh::sample::SampleKind::Delete => {
                        g.alive.remove(&service);
                    }
                }
            }
        })
        .background()
        .await
        .unwrap();
    session
}

/// At least `n` samples recorded, or the campaign done.
fn recorded(seen: &Shared, n: u64) -> bool {
    seen.lock()
        .unwrap()
        .progress
        .as_ref()
        .is_some_and(|p| p.recorded >= n || p.state == CampaignState::Done)
}

/// `paulctl ARGS` on the lab PC as `user` fails; prints why.
fn refused_by(rig: &Rig, user: Option<&str>, args: &[&str], who: &str) {
    let o = rig.paulctl(user, args, Duration::from_secs(60));
    assert!(!o.status.success(), "{who} got in: {}", output_text(&o));
    println!(
        "{who}: refused: {}",
        String::from_utf8_lossy(&o.stderr).trim()
    );
}

/// A fresh truth shows every bladder empty: nothing moved for `whom`.
fn assert_bench_empty(seen: &Shared, whom: &str) {
    let since = Instant::now();
    assert!(wait_until(Duration::from_secs(10), || truth_after(
        seen, since
    )));
    let f = fills(seen);
    assert!(
        f.iter().all(|x| *x < 1.0),
        "the bench moved for {whom}: {f:?}"
    );
}

/// Waits for the campaign's next sample after `what`.
fn goes_on(rig: &Rig, seen: &Shared, what: &str) {
    let before = seen
        .lock()
        .unwrap()
        .progress
        .as_ref()
        .map_or(0, |p| p.recorded);
    assert!(
        wait_until(Duration::from_secs(120), || recorded(seen, before + 1)),
        "the campaign did not go on after {what}\n{}",
        rig.logs()
    );
}

fn all_alive(seen: &Shared) -> bool {
    let g = seen.lock().unwrap();
    ALIVE.iter().all(|s| g.alive.contains(*s))
}

fn fills(seen: &Shared) -> Vec<f64> {
    seen.lock()
        .unwrap()
        .truth
        .as_ref()
        .map(|t| t.1.fills_ms.clone())
        .unwrap_or_default()
}

/// The truth arrives again after `since` (the rig PC reachable).
fn truth_after(seen: &Shared, since: Instant) -> bool {
    seen.lock()
        .unwrap()
        .truth
        .as_ref()
        .is_some_and(|t| t.0 > since)
}

/// Signal 11.
const SIGSEGV: i32 = 11;
/// How a service's death by SIGSEGV is reported.
const DIED_OF_SIGSEGV: &str = "died of SIGSEGV";

/// The whole scenario, run again once when (and only when) a service died of
/// SIGSEGV: a service on a TLS link crashes now and then (about 1 run in 7
/// here, with the router restarts and link cuts this test makes; where it
/// was caught, in zenoh 1.10.2's transmit thread `tx-0`); on a rig, systemd
/// and `paulctl up` start such a service again. Any other failure, or a
/// second crash, fails the test.
#[test]
fn a_rig_across_three_hosts_with_access_control_survives_its_network() {
    for attempt in 1..=2 {
        let Err(e) = std::panic::catch_unwind(the_rig_across_three_hosts) else {
            return;
        };
        let why = e
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        if attempt == 2 || !why.contains(DIED_OF_SIGSEGV) {
            std::panic::resume_unwind(e);
        }
        println!("FIGURES multi-host: {why} (zenoh's TLS transmit thread); the scenario once more");
    }
}

fn the_rig_across_three_hosts() {
    let Some(mut rig) = setup() else { return };
    let rt = tokio::runtime::Runtime::new().unwrap();
    let t0 = Instant::now();
    rig.start_router();
    rig.start_services();
    let seen: Shared = Arc::default();
    let _watch = rt.block_on(watch(&rig, "operator@paul", seen.clone()));
    assert!(
        wait_until(Duration::from_secs(90), || all_alive(&seen)),
        "the rig did not come up across hosts: alive {:?}\n{}",
        seen.lock().unwrap().alive,
        rig.logs()
    );
    println!(
        "FIGURES multi-host rig up (every service alive through the router) in {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    let long = Duration::from_secs(60);
    let bench = || {
        let o = rig.paulctl(Some("operator@paul"), &["valves", "state", "--json"], long);
        o.status.success()
            && serde_json::from_slice::<ValveState>(&o.stdout).is_ok_and(|v| v.connected)
    };
    assert!(
        wait_until(Duration::from_secs(60), bench),
        "the gateway never saw the bench\n{}",
        rig.logs()
    );
    let lit = rig.paulctl(
        Some("operator@paul"),
        &["valves", "led", "255", "255", "255"],
        long,
    );
    assert!(
        lit.status.success(),
        "the operator lights the beacon: {}",
        output_text(&lit)
    );

    // Who may not actuate: the bench does not move (the truth shows it).
    let refused = [
        (None, "no credentials"),
        (Some("viewer@paul"), "the viewer"),
        (Some("operator@lab2"), "the other rig's operator"),
        (Some("recorder@lab2"), "the other rig's recorder"),
    ];
    for (user, who) in refused {
        refused_by(&rig, user, &["valves", "inflate", "0", "300"], who);
    }
    assert_bench_empty(&seen, "a refused user");

    // A wrong password never connects.
    let bad = rig.d().join("bad.cred");
    std::fs::write(&bad, "operator@paul:not-the-password\n").unwrap();
    std::fs::set_permissions(&bad, std::fs::Permissions::from_mode(0o600)).unwrap();
    let bad_s = bad.display().to_string();
    refused_by(
        &rig,
        None,
        &["status", "--zenoh-credentials", &bad_s],
        "a wrong password",
    );

    // The viewer reads poses and asks the solver; its own valve command and
    // another rig's operator's, sent straight to the key, get no answer.
    let viewer_seen: Shared = Arc::default();
    let viewer = rt.block_on(watch(&rig, "viewer@paul", viewer_seen.clone()));
    let other = rt.block_on(watch(&rig, "operator@lab2", Arc::default()));
    let keys = paul_common::Keys::default();
    let inflate = ValveCommand::Inflate {
        channel: 0,
        ms: 300.0,
    };
    for (session, who) in [(&viewer, "viewer@paul"), (&other, "operator@lab2")] {
        let r = rt.block_on(query::<ValveReply>(
            session,
            &keys.valves_command(),
            &inflate,
            Duration::from_secs(3),
        ));
        assert!(r.is_err(), "{who} was answered on valves/command: {r:?}");
        // Nor may it ask the motion service (alive) to move the arm.
        let to = MoveRequest::new(
            MoveTarget {
                position_mm: [0.0, 0.0, -385.0],
                euler_zyx_deg: None,
            },
            Steering::default(),
        );
        let r = rt.block_on(query::<MoveReport>(
            session,
            &keys.motion_move(),
            &to,
            Duration::from_secs(3),
        ));
        assert!(r.is_err(), "{who} was answered on motion/move: {r:?}");
    }
    assert_bench_empty(&seen, "a refused query or move");
    // Asked until answered, within a deadline: an answer lost to a loaded
    // machine is not a refusal (a refused viewer is never answered, however
    // often it asks).
    let asked = Instant::now();
    let answered = wait_until(Duration::from_secs(40), || {
        rt.block_on(query::<SolverInfo>(
            &viewer,
            &keys.solver_info(),
            &(),
            Duration::from_secs(10),
        ))
        .is_ok()
    });
    assert!(
        answered,
        "the viewer may ask the solver: no answer in {:.1} s\n{}",
        asked.elapsed().as_secs_f64(),
        rig.logs()
    );
    // Anyone connected may stop the rig: the viewer's e-stop latches the bench.
    rt.block_on(async { viewer.put(keys.valves_estop(), "{}").await })
        .unwrap();
    let latched = || state_is(&seen, |s| s.latched_fault.is_some());
    assert!(
        wait_until(Duration::from_secs(10), latched),
        "the viewer's e-stop did not reach the bench\n{}",
        rig.logs()
    );
    let rearm = rig.paulctl(Some("operator@paul"), &["valves", "rearm"], long);
    assert!(
        rearm.status.success(),
        "the operator re-arms: {}",
        output_text(&rearm)
    );
    assert!(
        wait_until(Duration::from_secs(10), || !latched()),
        "still latched"
    );
    assert!(
        wait_until(Duration::from_secs(30), || viewer_seen
            .lock()
            .unwrap()
            .poses
            > 5),
        "the viewer reads no poses\n{}",
        rig.logs()
    );
    assert!(
        viewer_seen.lock().unwrap().truth.is_none(),
        "the viewer may not read the truth"
    );

    // A campaign through the cameras, with the router restarted in the middle.
    let out = rig.d().join("campaign.mcap");
    let out_s = out.display().to_string();
    let o = rig.paulctl(
        Some("operator@paul"),
        &[
            "campaign",
            "start",
            "--samples",
            "6",
            "--t-max-ms",
            "500",
            "--seed",
            "5",
            "--out",
            &out_s,
            "--wait-s",
            "60",
        ],
        long,
    );
    assert!(
        o.status.success(),
        "campaign start: {}\n{}",
        output_text(&o),
        rig.logs()
    );
    assert!(
        wait_until(Duration::from_secs(120), || recorded(&seen, 1)),
        "no sample\n{}",
        rig.logs()
    );

    rig.router = None; // SIGKILL
    let killed = Instant::now();
    assert!(
        wait_until(Duration::from_secs(20), || !all_alive(&seen)),
        "the router's death went unseen"
    );
    rig.start_router();
    let restarted = Instant::now();
    assert!(
        wait_until(Duration::from_secs(60), || all_alive(&seen)),
        "services did not come back after the router restart: {:?}\n{}",
        seen.lock().unwrap().alive,
        rig.logs()
    );
    let back = restarted.elapsed();
    goes_on(&rig, &seen, "the router restart");
    println!(
        "FIGURES router SIGKILLed and restarted {:.1} s later: every service back {:.1} s after the restart; \
         the campaign went on {:.1} s after it",
        (restarted - killed).as_secs_f64(),
        back.as_secs_f64(),
        restarted.elapsed().as_secs_f64()
    );

    // The lab PC's link down for 3 s.
    rig.lab.set_link("lab", false);
    let down = Instant::now();
    std::thread::sleep(Duration::from_secs(3)); // the outage itself, not a wait for an event
    let lost = !all_alive(&seen);
    rig.lab.set_link("lab", true);
    let up = Instant::now();
    assert!(
        wait_until(Duration::from_secs(60), || all_alive(&seen)),
        "the lab PC's services did not come back\n{}",
        rig.logs()
    );
    let rejoined = up.elapsed();
    goes_on(&rig, &seen, "the lab link came back");
    println!(
        "FIGURES lab PC link down {:.1} s: {}; the campaign's next sample {:.1} s after it came back",
        (up - down).as_secs_f64(),
        if lost {
            format!("its services were seen gone, and back {:.1} s after the link", rejoined.as_secs_f64())
        } else {
            "its sessions outlived the outage (zenoh's lease is 10 s), nothing to reconnect".to_string()
        },
        up.elapsed().as_secs_f64()
    );
    assert!(
        wait_until(Duration::from_secs(300), || seen
            .lock()
            .unwrap()
            .progress
            .as_ref()
            .is_some_and(|p| matches!(
                p.state,
                CampaignState::Done | CampaignState::Failed
            ))),
        "the campaign never ended\n{}",
        rig.logs()
    );
    let p = seen.lock().unwrap().progress.clone().unwrap();
    assert_eq!(p.state, CampaignState::Done, "{p:?}\n{}", rig.logs());
    let data = paul_common::dataset::read_dataset(&out).unwrap();
    let mut idx: Vec<u64> = data.samples.iter().map(|s| s.index).collect();
    idx.sort();
    let n = idx.len();
    idx.dedup();
    assert_eq!(idx.len(), n, "no index twice");
    assert!(
        n as u64 + p.failures >= 6,
        "{n} samples, {} discarded",
        p.failures
    );
    println!(
        "FIGURES campaign across hosts: {n} samples, {} discarded",
        p.failures
    );
    rig.assert_none_died();
    // The campaign gives the valves back as it ends; if that release was
    // lost (a query zenoh ends at once after the router's restart), the
    // hold lapses within its lease. A move before then is refused `busy`.
    let free = || state_is(&seen, |s| s.hold.is_none());
    assert!(
        wait_until(Duration::from_secs(15), free),
        "the campaign's hold on the valves never ended\n{}",
        rig.logs()
    );

    // The rig PC cut off in the middle of a move: first what the move will ask.
    let ik = rig.paulctl(
        Some("operator@paul"),
        &["ik", "30", "20", "-375", "--json"],
        long,
    );
    assert!(ik.status.success(), "ik: {}", output_text(&ik));
    let planned: IkReply = serde_json::from_slice(&ik.stdout).unwrap();
    let mv = {
        let mut c = rig.lab.command("lab", &bin("paulctl"));
        c.args([
            "move",
            "--position",
            "30,20,-375",
            "--pose-source",
            "truth",
            "--wait-s",
            "5",
        ])
        .arg("--config")
        .arg(&rig.cfg)
        .arg("--zenoh-credentials")
        .arg(rig.cred("operator@paul"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
        c.spawn().unwrap()
    };
    let inflating = || {
        state_is(&seen, |s| {
            s.channels
                .iter()
                .any(|c| c.mode == paul_common::msg::ChannelMode::Inflate)
        })
    };
    assert!(
        wait_until(Duration::from_secs(60), inflating),
        "the move never inflated\n{}",
        rig.logs()
    );
    rig.lab.set_link("rig", false);
    let cut = Instant::now();
    let mut mv = mv;
    let ended = wait_timeout(&mut mv, Duration::from_secs(60));
    assert!(ended.is_some(), "the move hung with the rig PC cut off");
    let move_s = cut.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs(2).saturating_sub(cut.elapsed())); // the outage
    rig.lab.set_link("rig", true);
    let back = Instant::now();
    let fresh_state = || {
        seen.lock()
            .unwrap()
            .state
            .as_ref()
            .is_some_and(|s| s.0 > back)
    };
    assert!(
        wait_until(Duration::from_secs(60), || truth_after(&seen, back)
            && fresh_state()),
        "no truth or state after the rig PC came back\n{}",
        rig.logs()
    );
    // Settled: the truth's fills stop changing.
    let mut last = fills(&seen);
    assert!(wait_until(Duration::from_secs(30), || {
        let now = fills(&seen);
        let still = now.iter().zip(&last).all(|(a, b)| (a - b).abs() < 0.5);
        last = now;
        still && !inflating()
    }));
    let truth = fills(&seen);
    let state = seen.lock().unwrap().state.clone().unwrap().1;
    assert!(state.connected, "{state:?}");
    for (c, (t, s)) in truth.iter().zip(&state.channels).enumerate() {
        assert!(*t <= 1000.0 + 1.0, "channel {c} past the budget: {t}");
        // Nothing more than the move asked (the flow's noise aside).
        assert!(
            *t <= planned.times_ms[c] * 1.15 + 5.0,
            "channel {c} holds {t:.0} ms-eq, the move asked {:.0}",
            planned.times_ms[c]
        );
        assert!(
            s.fill_ms + 2.0 >= *t,
            "channel {c}: the gateway estimates {:.1} ms-eq, the truth is {t:.1} (the estimate must not be below)",
            s.fill_ms
        );
    }
    println!(
        "FIGURES rig PC cut off mid-move: paulctl move ended {move_s:.1} s after the cut ({}); \
         the move asked {:?}; after the link returned truth fills {:?}, gateway estimates {:?}",
        {
            let o = mv.wait_with_output().unwrap();
            let all = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            all.lines()
                .rfind(|l| !l.trim().is_empty())
                .unwrap_or("")
                .to_string()
        },
        planned
            .times_ms
            .iter()
            .map(|x| x.round())
            .collect::<Vec<_>>(),
        truth.iter().map(|x| x.round()).collect::<Vec<_>>(),
        state
            .channels
            .iter()
            .map(|c| c.fill_ms.round())
            .collect::<Vec<_>>()
    );
    rig.assert_none_died();
}
