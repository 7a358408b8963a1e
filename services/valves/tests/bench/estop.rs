//! `<ns>/valves/estop` and `vent_all`: every channel vents at once; the
//! e-stop latches until `rearm`; a command cut short says so.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use crate::support::Rig;
use paul_emulator::BenchOptions;
use paul_protocol::ChannelMode;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn estop_vents_and_latches_until_rearm_and_vent_all_does_not_latch() {
    let mut rig = Rig::new(BenchOptions::default()).await;
    rig.start_gateway().await;
    rig.command(r#"{"op":"inflate","channel":6,"ms":100}"#)
        .await
        .unwrap();

    // A long inflation, cut short by an e-stop put on the topic.
    let client = rig.client.clone();
    let key = rig.keys.valves_command();
    let pending = tokio::spawn(async move {
        let replies = client
            .get(key)
            .payload(r#"{"op":"inflate","channel":0,"ms":900}"#)
            .timeout(Duration::from_secs(10))
            .await
            .unwrap();
        let r = replies.recv_async().await.unwrap();
        let e = r.result().expect_err("cut short");
        serde_json::from_slice::<serde_json::Value>(&e.payload().to_bytes()).unwrap()
    });
    rig.bench
        .wait_for(Duration::from_secs(3), |s| {
            s.outputs.valves[0] == ChannelMode::Inflate
        })
        .expect("the inflation starts");
    rig.client.put(rig.keys.valves_estop(), "{}").await.unwrap();
    let s = rig
        .bench
        .wait_for(Duration::from_secs(2), |s| s.state.latched.is_some())
        .expect("the e-stop latches");
    assert!(s.outputs.modes().iter().all(|&m| m == ChannelMode::Exhaust));
    let err = pending.await.unwrap();
    assert_eq!(err["error"], "vented", "{err}");
    let st = rig
        .wait_state(Duration::from_secs(2), |s| s["latched_fault"] == "e-stop")
        .await
        .expect("the state shows the latch");
    println!("after e-stop: {}", st["faults"]);
    let err = rig
        .command(r#"{"op":"inflate","channel":0,"ms":10}"#)
        .await
        .expect_err("e-stopped");
    assert_eq!(err["error"], "estopped", "{err}");
    rig.command(r#"{"op":"rearm"}"#).await.unwrap();
    assert_eq!(rig.bench.snapshot().state.latched, None);

    // vent_all: everything exhausts, nothing latches, commands go on.
    rig.command(r#"{"op":"inflate","channel":3,"ms":50}"#)
        .await
        .unwrap();
    rig.command(r#"{"op":"vent_all"}"#).await.unwrap();
    let s = rig.bench.snapshot();
    assert_eq!(s.state.latched, None);
    assert!(s.outputs.modes().iter().all(|&m| m == ChannelMode::Exhaust));
    rig.command(r#"{"op":"led","rgb":[1,2,3]}"#).await.unwrap();
    assert_eq!(rig.bench.snapshot().outputs.led, [1, 2, 3]);
    rig.stop_gateway().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bench_reboot_is_noticed_and_the_state_resyncs() {
    let mut rig = Rig::new(BenchOptions::default()).await;
    rig.start_gateway().await;
    rig.command(r#"{"op":"inflate","channel":5,"ms":80}"#)
        .await
        .unwrap();
    rig.bench.reboot().unwrap();
    let s = rig
        .wait_state(Duration::from_secs(5), |s| {
            s["connected"] == true
                && s["link"]["handshakes"].as_u64() >= Some(2)
                && s["channels"][5]["fill_ms"] == 0.0
        })
        .await
        .expect("the gateway re-handshakes with the rebooted bench");
    println!("after reboot: faults {}", s["faults"]);
    assert_eq!(s["times_ms"][5], 0.0);
    rig.command(r#"{"op":"inflate","channel":5,"ms":20}"#)
        .await
        .unwrap();
    rig.stop_gateway().await;
}
