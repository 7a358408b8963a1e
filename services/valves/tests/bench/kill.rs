//! Killing the gateway (SIGKILL, the real `paul-valves` binary) during an
//! inflation makes the bench exhaust everything within 400 ms.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::{Child, Command, Stdio};
use std::time::Duration;

use crate::support::{free_port, rig_config};
use paul_common::session::{self, ZenohArgs};
use paul_common::Keys;
use paul_emulator::{BenchOptions, EmulatedBench, RecordingPlant};
use paul_protocol::ChannelMode;

/// Kills and reaps the child however the test ends.
struct Reap(Child);

impl Drop for Reap {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn killing_the_gateway_mid_inflation_vents_within_400_ms() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("bench");
    let bench = EmulatedBench::start(
        BenchOptions {
            link: Some(link.clone()),
            ..BenchOptions::default()
        },
        RecordingPlant::paul(),
    )
    .unwrap();
    let port = free_port();
    let config = rig_config(dir.path(), &link, port);
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let mut child = Reap(
        Command::new(env!("CARGO_BIN_EXE_paul-valves"))
            .arg("-c")
            .arg(&config.path)
            .env("PAUL_LOG", "info")
            .stdin(Stdio::null())
            .spawn()
            .expect("the paul-valves binary starts"),
    );
    let client = session::open(&config, session::Participant::Tool, &ZenohArgs::default())
        .await
        .unwrap();
    let sub = client
        .declare_subscriber(keys.valves_state())
        .await
        .unwrap();
    let connected = tokio::time::timeout(Duration::from_secs(20), async {
        loop {
            let s = sub.recv_async().await.unwrap();
            let v: serde_json::Value = serde_json::from_slice(&s.payload().to_bytes()).unwrap();
            if v["connected"] == true {
                break;
            }
        }
    })
    .await;
    assert!(connected.is_ok(), "paul-valves connects to the bench");

    // An 800 ms inflation; the reply never comes (the gateway dies).
    let replies = client
        .get(keys.valves_command())
        .payload(r#"{"op":"inflate","channel":0,"ms":800}"#)
        .timeout(Duration::from_secs(5))
        .await
        .unwrap();
    let started = bench
        .wait_for(Duration::from_secs(5), |s| {
            s.outputs.valves[0] == ChannelMode::Inflate
        })
        .expect("the inflation starts");
    // Kill it 100 ms into the inflation, on the bench's clock.
    bench
        .wait_for(Duration::from_secs(5), |s| s.now_ms >= started.now_ms + 100)
        .expect("the bench's clock runs 100 ms into the inflation");

    // SIGKILL: no chance to say goodbye.
    child.0.kill().expect("SIGKILL the gateway");
    let killed_at = bench.snapshot().now_ms;
    let _ = child.0.wait();
    let vented = bench
        .wait_for(Duration::from_secs(3), |s| {
            s.outputs.modes().iter().all(|&m| m == ChannelMode::Exhaust)
        })
        .expect("the bench vents after losing the host");
    let after = vented.now_ms - killed_at;
    let inflated = bench.plant().inflated_ms(0);
    println!(
        "killed at bench t={killed_at} ms; every channel exhausting {after} ms later; channel 0 inflated {inflated} of 800 ms; latched {:?}",
        vented.state.latched
    );
    assert!(after <= 400, "vented {after} ms after the kill");
    assert!(inflated < 800);
    assert!(vented.state.latched.is_some());
    drop(replies);
    drop(child);
}
