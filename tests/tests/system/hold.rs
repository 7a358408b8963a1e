//! One driver of the valves at a time, on the simulated rig (`paul-sim`,
//! `paul-valves`, `paul-recorder` at 10× real time, poses from the truth):
//! (a) while a campaign runs, `paulctl valves set` is refused with `busy`,
//! naming the campaign, and the e-stop still vents and latches; (b) a
//! recorder SIGKILLed mid-campaign stops renewing its hold: the valves are
//! free again within 6 s, and the gateway answered all along; (c) a hold
//! this test takes itself over zenoh refuses a campaign's start, naming the
//! holder, and once released the campaign starts, runs and gives the hold
//! back; (d) a campaign that could not reach the gateway at its start, and
//! finds the valves held once it runs, ends failed with the reason.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::path::Path;
use std::process::Output;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use paul_common::msg::{
    CampaignProgress, CampaignState, ValveCommand, ValveReply, ValveRequest, ValveState,
};
use paul_common::query::{query, QueryError};
use paul_common::{Keys, RigConfig};
use paul_integration::*;

fn logs(dir: &Path) -> String {
    service_logs(dir, &["sim", "valves", "recorder"])
}

const SHORT: Duration = Duration::from_secs(30);

fn ctl(cfg: &Path, args: &[&str]) -> Output {
    paulctl(cfg, args, SHORT)
}

fn valve_state(cfg: &Path) -> Option<ValveState> {
    let out = ctl(cfg, &["valves", "state", "--json"]);
    out.status
        .success()
        .then(|| serde_json::from_slice(&out.stdout).unwrap())
}

/// The current or last campaign (`status` exits non-zero for a failed one).
fn status(cfg: &Path) -> CampaignProgress {
    let out = ctl(cfg, &["campaign", "status", "--json"]);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| panic!("{e}: {}", output_text(&out)))
}

/// Waits for the gateway to see the bench, re-arming a latch.
fn ready(cfg: &Path, dir: &Path) {
    let up = wait_for(SHORT, Duration::from_millis(200), || {
        let s = valve_state(cfg)?;
        if s.connected && s.latched_fault.is_none() {
            return Some(());
        }
        if s.connected {
            ctl(cfg, &["valves", "rearm"]);
        }
        None
    });
    assert!(up.is_some(), "the gateway never connected\n{}", logs(dir));
}

fn campaign(cfg: &Path, out: &Path, samples: &str) -> Output {
    ctl(
        cfg,
        &[
            "campaign",
            "start",
            "--samples",
            samples,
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

/// Every valve state the gateway publishes, with when it arrived.
type States = Arc<Mutex<Vec<(Instant, ValveState)>>>;

fn held_by(s: &ValveState) -> Option<&str> {
    s.hold.as_ref().map(|h| h.holder.as_str())
}

#[test]
fn one_driver_of_the_valves_at_a_time() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 10.0);
    let _sim = start_service(&cfg, "sim", d);
    let _valves = start_service(&cfg, "valves", d);
    ready(&cfg, d);
    let mut recorder = start_service(&cfg, "recorder", d);

    let rt = tokio::runtime::Runtime::new().unwrap();
    let loaded = RigConfig::load(&cfg).unwrap();
    let keys = Keys::new(loaded.rig.rig.namespace.clone());
    let session = rt.block_on(async {
        paul_common::session::open(
            &loaded,
            paul_common::session::Participant::Tool,
            &Default::default(),
        )
        .await
        .unwrap()
    });
    let states: States = Arc::default();
    let log = states.clone();
    let _sub = rt.block_on(async {
        session
            .declare_subscriber(keys.valves_state())
            .callback(move |s| {
                if let Ok(v) = serde_json::from_slice::<ValveState>(&s.payload().to_bytes()) {
                    log.lock().unwrap().push((Instant::now(), v));
                }
            })
            .await
            .unwrap()
    });
    let seen_since = |t: Instant, f: &dyn Fn(&ValveState) -> bool| -> Option<Instant> {
        states
            .lock()
            .unwrap()
            .iter()
            .find(|(at, s)| *at >= t && f(s))
            .map(|(at, _)| *at)
    };

    // (a) A campaign holds the valves: a move by hand is refused, naming it.
    let ca = d.join("c-a.mcap");
    let out = campaign(&cfg, &ca, "40");
    assert!(out.status.success(), "{}\n{}", output_text(&out), logs(d));
    let s = valve_state(&cfg).unwrap();
    let hold = s.hold.clone().expect("the campaign holds the valves");
    assert_eq!(hold.holder, "campaign c-a", "{hold:?}");
    assert_eq!(hold.what, "uniform campaign, 40 samples", "{hold:?}");
    let shown = String::from_utf8_lossy(&ctl(&cfg, &["valves", "state"]).stdout).into_owned();
    assert!(shown.contains("HELD by campaign c-a"), "{shown}");
    let set = ctl(
        &cfg,
        &[
            "valves", "set", "100", "0", "0", "0", "0", "0", "0", "0", "0",
        ],
    );
    let said = output_text(&set);
    assert!(!set.status.success(), "{said}");
    assert!(
        said.contains("busy")
            && said.contains("held by campaign c-a (uniform campaign, 40 samples) since"),
        "{said}"
    );
    println!(
        "FIGURES refused while held: {}",
        String::from_utf8_lossy(&set.stderr).trim()
    );
    for other in [vec!["valves", "vent"], vec!["valves", "led", "1", "2", "3"]] {
        let o = ctl(&cfg, &other);
        assert!(
            !o.status.success() && output_text(&o).contains("busy"),
            "{other:?}: {}",
            output_text(&o)
        );
    }
    // The e-stop needs no hold: every channel vents and the bench latches.
    let before_estop = Instant::now();
    let e = ctl(&cfg, &["valves", "estop"]);
    assert!(e.status.success(), "{}", output_text(&e));
    assert!(
        wait_until(Duration::from_secs(5), || seen_since(before_estop, &|s| s
            .latched_fault
            .is_some())
        .is_some()),
        "no latched state after the e-stop\n{}",
        logs(d)
    );
    // ... and it vents: latched, every bladder exhausting or empty (the
    // first latched state may still carry the modes from before; the
    // campaign does not re-arm an e-stop: it stays latched).
    let venting = |s: &ValveState| {
        s.latched_fault.is_some()
            && s.channels
                .iter()
                .all(|c| c.mode == paul_common::msg::ChannelMode::Exhaust || c.is_empty())
    };
    assert!(
        wait_until(Duration::from_secs(5), || seen_since(
            before_estop,
            &venting
        )
        .is_some()),
        "the e-stop latched without venting\n{}",
        logs(d)
    );
    let latched_at = seen_since(before_estop, &|s| s.latched_fault.is_some()).unwrap();
    let venting_at = seen_since(before_estop, &venting).unwrap();
    let vented = states
        .lock()
        .unwrap()
        .iter()
        .find(|(at, _)| *at == venting_at)
        .map(|(_, s)| s.clone())
        .unwrap();
    // Still held by the campaign, or already given back: the campaign ends
    // on the e-stop (no tool re-arms one) and releases the valves.
    assert!(
        matches!(held_by(&vented), Some("campaign c-a") | None),
        "{vented:?}"
    );
    println!(
        "FIGURES e-stop while held by {:?}: latched ({:?}) {:.0} ms after `paulctl valves estop` began (its start-up included), every bladder exhausting or empty {:.0} ms after that",
        held_by(&vented),
        vented.latched_fault,
        (latched_at - before_estop).as_secs_f64() * 1e3,
        (venting_at - latched_at).as_secs_f64() * 1e3,
    );
    // The e-stop cut the campaign's command short (it fails, saying so) or
    // it is stopped here: either way it ends.
    let stop = paulctl(&cfg, &["campaign", "stop"], Duration::from_secs(120));
    let end = status(&cfg);
    assert!(
        matches!(end.state, CampaignState::Failed | CampaignState::Stopped),
        "{end:?}\n{}",
        output_text(&stop)
    );
    println!(
        "FIGURES the campaign after the e-stop: {:?}, {:?}",
        end.state, end.error
    );
    // Its end gave the hold back.
    assert!(
        wait_for(Duration::from_secs(10), Duration::from_millis(200), || {
            valve_state(&cfg).filter(|s| s.hold.is_none())
        })
        .is_some(),
        "the hold outlived the campaign\n{}",
        logs(d)
    );
    ready(&cfg, d);

    // (b) The recorder SIGKILLed mid-campaign: free again within the lease.
    let cb = d.join("c-b.mcap");
    let out = campaign(&cfg, &cb, "40");
    assert!(out.status.success(), "{}\n{}", output_text(&out), logs(d));
    assert!(
        wait_for(Duration::from_secs(60), Duration::from_millis(200), || {
            let p = status(&cfg);
            (p.index.unwrap_or(0) >= 1).then_some(())
        })
        .is_some(),
        "the campaign never got going\n{}",
        logs(d)
    );
    assert_eq!(
        valve_state(&cfg).as_ref().and_then(held_by),
        Some("campaign c-b")
    );
    recorder.0.kill().unwrap();
    let killed = Instant::now();
    let _ = recorder.0.wait();
    let mut refused = 0;
    let freed = wait_for(Duration::from_secs(6), Duration::from_millis(100), || {
        let o = ctl(
            &cfg,
            &["valves", "set", "0", "0", "0", "0", "0", "0", "0", "0", "0"],
        );
        if o.status.success() {
            return Some(killed.elapsed());
        }
        // Refused by a gateway that answers, never silence.
        let said = output_text(&o);
        assert!(
            said.contains("busy") && said.contains("campaign c-b"),
            "{said}"
        );
        refused += 1;
        None
    });
    let freed =
        freed.unwrap_or_else(|| panic!("the valves still held 6 s after the SIGKILL\n{}", logs(d)));
    let lapsed = seen_since(killed, &|s| s.hold.is_none()).map(|t| t - killed);
    println!(
        "FIGURES SIGKILL mid-campaign: the state showed the valves free after {:.2} s, `paulctl valves set` succeeded after {:.2} s ({refused} refused with busy before)",
        lapsed.map_or(f64::NAN, |l| l.as_secs_f64()),
        freed.as_secs_f64()
    );
    assert!(
        lapsed.is_some_and(|l| l < Duration::from_secs(6)),
        "{lapsed:?}"
    );

    // (c) A hold of the test's own: a campaign's start is refused, naming it.
    let recorder = start_service(&cfg, "recorder", d);
    ready(&cfg, d);
    let key = keys.valves_command();
    let ask = |cmd: ValveCommand| -> Result<ValveReply, QueryError> {
        let req = ValveRequest::new(cmd, Some("test-tool"));
        rt.block_on(query::<ValveReply>(&session, &key, &req, SHORT))
    };
    let took = ask(ValveCommand::Hold {
        what: "a test's hold".into(),
        lease_ms: Some(30_000.0),
    })
    .unwrap();
    assert_eq!(
        took.state.hold.as_ref().map(|h| h.holder.as_str()),
        Some("test-tool")
    );
    let cc = d.join("c-c.mcap");
    let started = wait_for(SHORT, Duration::from_millis(300), || {
        let o = campaign(&cfg, &cc, "3");
        // The recorder may still be joining the rig: retry until it answers.
        (o.status.success() || output_text(&o).contains("refused")).then_some(o)
    })
    .unwrap_or_else(|| panic!("the recorder never answered\n{}", logs(d)));
    let said = output_text(&started);
    assert!(!started.status.success(), "{said}");
    assert!(
        said.contains("busy") && said.contains("held by test-tool (a test's hold)"),
        "{said}"
    );
    assert!(!cc.exists(), "a refused campaign wrote nothing");
    println!(
        "FIGURES campaign refused: {}",
        String::from_utf8_lossy(&started.stderr).trim()
    );
    // Someone else cannot release it; its holder can.
    let other = rt
        .block_on(query::<ValveReply>(
            &session,
            &key,
            &ValveRequest::new(ValveCommand::Release, Some("intruder")),
            SHORT,
        ))
        .unwrap_err();
    assert!(other.to_string().contains("busy"), "{other}");
    let released = ask(ValveCommand::Release).unwrap();
    assert!(released.state.hold.is_none(), "{released:?}");
    let out = campaign(&cfg, &cc, "3");
    assert!(out.status.success(), "{}\n{}", output_text(&out), logs(d));
    let done = wait_for(Duration::from_secs(120), Duration::from_millis(500), || {
        let p = status(&cfg);
        (p.state != CampaignState::Running && p.state != CampaignState::Waiting).then_some(p)
    })
    .unwrap();
    assert_eq!(done.state, CampaignState::Done, "{done:?}\n{}", logs(d));
    assert!(
        wait_for(Duration::from_secs(10), Duration::from_millis(200), || {
            valve_state(&cfg).filter(|s| s.hold.is_none())
        })
        .is_some(),
        "the hold outlived the campaign\n{}",
        logs(d)
    );
    drop(recorder);
}

/// A campaign that could not reach the gateway at its start takes the hold
/// in its run; another tool holding the valves then ends it failed, the
/// gateway's reason in its status. A stand-in gateway (this test's own
/// queryable) drops the first hold request unanswered, and the query's one
/// retry after it (`paul_common::query`), as if absent, and refuses every
/// later one with `busy`.
#[test]
fn a_campaign_that_finds_the_valves_held_once_running_fails_saying_why() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = scaled_config(d, 10.0);
    let _sim = start_service(&cfg, "sim", d);
    let _recorder = start_service(&cfg, "recorder", d);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let loaded = RigConfig::load(&cfg).unwrap();
    let keys = Keys::new(loaded.rig.rig.namespace.clone());
    let asked = Arc::new(Mutex::new(Vec::<ValveRequest>::new()));
    let log = asked.clone();
    let _gateway = rt.block_on(async {
        let session = paul_common::session::open(
            &loaded,
            paul_common::session::Participant::Tool,
            &Default::default(),
        )
        .await
        .unwrap();
        let q = session
            .declare_queryable(keys.valves_command())
            .await
            .unwrap();
        tokio::spawn(async move {
            while let Ok(query) = q.recv_async().await {
                let body = query.payload().map(|p| p.to_bytes().into_owned());
                let req: ValveRequest = serde_json::from_slice(&body.unwrap_or_default()).unwrap();
                let unanswered = {
                    let mut log = log.lock().unwrap();
                    log.push(req);
                    log.len() <= 2
                };
                if !unanswered {
                    let busy = paul_common::msg::ErrorReply::new(
                        paul_common::msg::ErrorKind::Busy,
                        "the valves are held by fake-tool (a stand-in's hold) since 1.0 s; wait for it to end, or stop it",
                    );
                    paul_common::query::reply::<ValveReply>(&query, Err(busy)).await;
                }
            }
        });
        session
    });
    let out_file = d.join("c-d.mcap");
    let out = wait_for(SHORT, Duration::from_millis(300), || {
        let o = campaign(&cfg, &out_file, "3");
        out_file.exists().then_some(o)
    })
    .unwrap_or_else(|| panic!("the recorder never started the campaign\n{}", logs(d)));
    assert!(out.status.success(), "{}\n{}", output_text(&out), logs(d));
    let end = wait_for(Duration::from_secs(60), Duration::from_millis(300), || {
        let p = status(&cfg);
        (p.state != CampaignState::Running && p.state != CampaignState::Waiting).then_some(p)
    })
    .unwrap_or_else(|| panic!("the campaign never ended\n{}", logs(d)));
    assert_eq!(end.state, CampaignState::Failed, "{end:?}");
    let why = end.error.clone().unwrap_or_default();
    assert!(
        why.contains("busy") && why.contains("held by fake-tool"),
        "{end:?}"
    );
    let asked = asked.lock().unwrap().clone();
    assert!(asked.len() >= 3, "{asked:?}");
    assert!(
        asked
            .iter()
            .all(|r| matches!(r.command, ValveCommand::Hold { .. })
                && r.holder.as_deref() == Some("campaign c-d")),
        "nothing but the hold was asked: {asked:?}"
    );
    println!(
        "FIGURES held once running: the campaign {:?}: {why}",
        end.state
    );
}
