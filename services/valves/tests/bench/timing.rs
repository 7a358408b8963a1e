//! Every timed command completes within ±5 ms of its duration, over a real
//! pty against the emulated bench, through zenoh.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::{Duration, Instant};

use crate::support::{print_distribution, Rig};
use paul_emulator::BenchOptions;
use paul_protocol::ChannelMode;
use paul_testkit::wait_until_async;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn timed_commands_complete_within_5_ms_of_their_duration() {
    let mut rig = Rig::new(BenchOptions::default()).await;
    rig.start_gateway().await;
    let t0 = rig.bench.snapshot().now_ms;
    let mut wall_err = Vec::new();
    let mut valve_err = Vec::new();
    let mut sent = Vec::new();
    // 25 inflate/exhaust pairs over the nine channels: 50 timed commands.
    for i in 0..25u64 {
        let c = (i % 9) as usize;
        let ms = 20 + (i * 37) % 180;
        for (op, wire) in [
            ("inflate", ms),
            ("exhaust", (ms as f64 * 1.45).round() as u64),
        ] {
            let start = Instant::now();
            let r = rig
                .command(&format!(r#"{{"op":"{op}","channel":{c},"ms":{ms}}}"#))
                .await
                .unwrap_or_else(|e| panic!("{op} {c} {ms}: {e}"));
            let took = start.elapsed().as_secs_f64() * 1e3;
            wall_err.push(took - wire as f64);
            let step = &r["steps"][0];
            assert_eq!(step["ms"], wire, "{r}");
            valve_err.push(step["actual_ms"].as_f64().unwrap() - wire as f64);
            sent.push((c, op, wire));
        }
    }
    // What the valves did, on the bench's own millisecond clock (the plant
    // sees a valve close on the millisecond after the completion).
    let all_closed = wait_until_async(Duration::from_secs(2), || {
        let plant = rig.bench.plant();
        let since: Vec<_> = plant.openings.iter().filter(|o| o.start_ms > t0).collect();
        since.len() >= sent.len() && since.iter().all(|o| !o.open)
    })
    .await;
    assert!(
        all_closed,
        "the bench closes the last of the {} valve openings",
        sent.len()
    );
    let plant = rig.bench.plant().clone();
    let mut opened: Vec<_> = plant.openings.iter().filter(|o| o.start_ms > t0).collect();
    opened.sort_by_key(|o| o.start_ms);
    assert_eq!(opened.len(), sent.len(), "one valve opening per command");
    let mut bench_err = Vec::new();
    let mut bench_wall_err = Vec::new();
    for (o, (c, op, wire)) in opened.iter().zip(&sent) {
        let mode = if *op == "inflate" {
            ChannelMode::Inflate
        } else {
            ChannelMode::Exhaust
        };
        assert_eq!((o.channel, o.mode, o.open), (*c, mode, false));
        bench_err.push(o.ms as f64 - *wire as f64);
        bench_wall_err.push(o.wall_us as f64 / 1e3 - *wire as f64);
    }
    let v = print_distribution("valve time at the bench - duration", &mut bench_err);
    print_distribution(
        "valve time at the bench in real time - duration (informative)",
        &mut bench_wall_err,
    );
    print_distribution("actual_ms reported - duration", &mut valve_err);
    print_distribution(
        "wall clock request->reply - duration (informative)",
        &mut wall_err,
    );
    assert!(v[0] >= -5.0 && v[3] <= 5.0, "valve timing off: {v:?}");
    rig.stop_gateway().await;
}
