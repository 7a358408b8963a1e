//! Closing and re-opening the pty (an unplug): the gateway reports it,
//! reconnects by itself, and its state matches the bench again.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use crate::support::Rig;
use paul_emulator::BenchOptions;
use serde_json::Value;

fn fills(state: &Value) -> Vec<f64> {
    state["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["fill_ms"].as_f64().unwrap())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unplug_is_reported_and_the_gateway_reconnects_and_resyncs() {
    let mut rig = Rig::new(BenchOptions::default()).await;
    rig.start_gateway().await;
    rig.command(r#"{"op":"inflate","channel":4,"ms":120}"#)
        .await
        .unwrap();

    // Short unplug: the bench keeps its air.
    rig.bench.unplug().unwrap();
    let down = rig
        .wait_state(Duration::from_secs(5), |s| s["connected"] == false)
        .await
        .expect("the state reports the unplug");
    println!("while unplugged: problem = {}", down["problem"]);
    let err = rig
        .command(r#"{"op":"inflate","channel":0,"ms":10}"#)
        .await
        .expect_err("no commands while unplugged");
    assert_eq!(err["error"], "disconnected", "{err}");
    rig.bench.replug().unwrap();
    let up = rig
        .wait_state(Duration::from_secs(10), |s| {
            s["connected"] == true && s["link"]["reconnects"].as_u64() >= Some(1)
        })
        .await
        .expect("the gateway reconnects by itself");
    let bench = rig.bench.snapshot();
    let bench_fills: Vec<f64> = bench.state.channels[..9]
        .iter()
        .map(|c| f64::from(c.fill.as_ms_f32()))
        .collect();
    assert_eq!(fills(&up), bench_fills, "state matches the bench");

    // Long unplug: the bench's watchdog vents and latches; the gateway's
    // state shows it after the reconnect.
    rig.bench.unplug().unwrap();
    rig.wait_state(Duration::from_secs(5), |s| s["connected"] == false)
        .await
        .unwrap();
    rig.bench
        .wait_for(Duration::from_secs(3), |s| s.state.latched.is_some())
        .expect("the bench vents when the host goes away");
    rig.bench.replug().unwrap();
    let up = rig
        .wait_state(Duration::from_secs(10), |s| {
            s["connected"] == true && s["link"]["reconnects"].as_u64() >= Some(2)
        })
        .await
        .unwrap();
    assert_eq!(up["latched_fault"], "heartbeat lost", "{up}");
    let err = rig
        .command(r#"{"op":"inflate","channel":0,"ms":10}"#)
        .await
        .expect_err("latched");
    assert_eq!(err["error"], "latched", "{err}");
    rig.command(r#"{"op":"rearm"}"#).await.unwrap();
    let r = rig
        .command(r#"{"op":"set","times_ms":[0,0,0,0,0,0,0,30,0]}"#)
        .await
        .unwrap();
    println!("after rearm: {}", r["steps"]);
    let s = rig
        .wait_state(Duration::from_secs(2), |s| s["latched_fault"].is_null())
        .await
        .unwrap();
    let bench = rig.bench.snapshot();
    assert_eq!(
        fills(&s)[7],
        f64::from(bench.state.channels[7].fill.as_ms_f32())
    );
    rig.stop_gateway().await;
}
