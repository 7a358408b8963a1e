//! The bench faster than real time, behind the gateway.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Instant;

use crate::support::Rig;
use paul_emulator::BenchOptions;
use paul_protocol::ChannelMode;

/// The bench at 5× real time: valve times stay exact on the bench's clock
/// (the gateway heartbeats every 10 ms, well inside the watchdog's timeout
/// on the scaled clock, so it never trips).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bench_faster_than_real_time_keeps_exact_valve_times() {
    let mut rig = Rig::with_heartbeat(
        BenchOptions {
            time_scale: 5.0,
            ..BenchOptions::default()
        },
        10,
    )
    .await;
    rig.start_gateway().await;
    let t0 = rig.bench.snapshot().now_ms;
    let mut sent = Vec::new();
    for i in 0..10u64 {
        let c = (i % 3 * 3) as usize;
        let ms = 100 + i * 30;
        let start = Instant::now();
        rig.command(&format!(r#"{{"op":"inflate","channel":{c},"ms":{ms}}}"#))
            .await
            .unwrap();
        sent.push((c, ms, start.elapsed().as_secs_f64() * 1e3));
    }
    let plant = rig.bench.plant().clone();
    let opened = plant.openings_since(t0 + 1, ChannelMode::Inflate);
    assert_eq!(opened.len(), sent.len());
    for (o, (c, ms, wall)) in opened.iter().zip(&sent) {
        assert_eq!((o.channel, o.ms), (*c, *ms));
        println!(
            "{ms} simulated ms took {wall:.1} ms of wall clock (ideal {:.1})",
            *ms as f64 / 5.0
        );
    }
    assert_eq!(rig.bench.snapshot().state.latched, None);
    rig.stop_gateway().await;
}
