//! With 1 % of the bytes on the line corrupted in both directions, every
//! command still completes and the valves do exactly what was asked.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use crate::support::Rig;
use paul_emulator::BenchOptions;
use paul_protocol::ChannelMode;
use paul_testkit::wait_until_async;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_percent_corrupt_bytes_no_wrong_actuation_every_command_completes() {
    let mut rig = Rig::new(BenchOptions {
        seed: 42,
        ..BenchOptions::default()
    })
    .await;
    rig.start_gateway().await;
    // PAUL_TEST_NOISE overrides the rate, to stress the link by hand.
    let rate: f64 = std::env::var("PAUL_TEST_NOISE")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.01);
    rig.bench.set_corruption(rate).unwrap();
    let t0 = rig.bench.snapshot().now_ms;
    let mut expected = Vec::new();
    for i in 0..30u64 {
        let c = (i % 9) as usize;
        let ms = 10 + (i * 53) % 90;
        for (op, wire, mode) in [
            ("inflate", ms, ChannelMode::Inflate),
            (
                "exhaust",
                (ms as f64 * 1.45).round() as u64,
                ChannelMode::Exhaust,
            ),
        ] {
            let r = rig
                .command(&format!(r#"{{"op":"{op}","channel":{c},"ms":{ms}}}"#))
                .await
                .unwrap_or_else(|e| panic!("{op} {c} {ms} failed on a noisy line: {e}"));
            assert_eq!(r["steps"][0]["ms"], wire, "{r}");
            expected.push((c, mode, wire));
        }
    }
    // The plant sees a valve close on the millisecond after its completion.
    let all_closed = wait_until_async(Duration::from_secs(2), || {
        let plant = rig.bench.plant();
        let since: Vec<_> = plant.openings.iter().filter(|o| o.start_ms > t0).collect();
        since.len() >= expected.len() && since.iter().all(|o| !o.open)
    })
    .await;
    assert!(
        all_closed,
        "the bench closes the last of the {} valve openings",
        expected.len()
    );
    let snap = rig.bench.snapshot();
    let plant = rig.bench.plant().clone();
    let mut opened: Vec<_> = plant.openings.iter().filter(|o| o.start_ms > t0).collect();
    opened.sort_by_key(|o| o.start_ms);
    let got: Vec<_> = opened.iter().map(|o| (o.channel, o.mode, o.ms)).collect();
    assert_eq!(
        got, expected,
        "the valves did exactly the commands, in order, for exactly their durations"
    );
    assert_eq!(
        snap.state.latched, None,
        "no heartbeat loss on a noisy line"
    );
    let state = rig
        .wait_state(Duration::from_secs(2), |_| true)
        .await
        .unwrap();
    println!(
        "corrupted {} bytes; bench counted {} corrupt frames; gateway: {} corrupt frames, {} resends, {} completions inferred",
        snap.line.corrupted_bytes,
        snap.state.counters.rx_corrupt,
        state["link"]["rx_corrupt"],
        state["link"]["resends"],
        state["link"]["inferred_completions"],
    );
    assert!(snap.line.corrupted_bytes > 0);
    rig.bench.set_corruption(0.0).unwrap();
    rig.stop_gateway().await;
}
