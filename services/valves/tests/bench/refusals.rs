//! Refused and malformed requests: a clear error that names the field, and
//! no valve moves.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use crate::support::Rig;
use paul_emulator::BenchOptions;
use paul_protocol::ChannelMode;

/// Valve openings (inflate or exhaust) that began after `t0`.
fn moves_since(rig: &Rig, t0: u64) -> usize {
    let p = rig.bench.plant();
    p.openings_since(t0 + 1, ChannelMode::Inflate).len()
        + p.openings_since(t0 + 1, ChannelMode::Exhaust).len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_and_bad_requests_name_the_field_and_move_nothing() {
    let mut rig = Rig::new(BenchOptions::default()).await;
    rig.start_gateway().await;
    rig.command(r#"{"op":"inflate","channel":0,"ms":100}"#)
        .await
        .unwrap();
    rig.command(r#"{"op":"inflate","channel":1,"ms":100}"#)
        .await
        .unwrap();
    rig.command(r#"{"op":"inflate","channel":3,"ms":900}"#)
        .await
        .unwrap();
    let t0 = rig.bench.snapshot().now_ms;

    let cases: &[(&str, &str, &str)] = &[
        // a third bladder in segment 0
        (
            r#"{"op":"inflate","channel":2,"ms":50}"#,
            "refused",
            "channel",
        ),
        // past the budget
        (r#"{"op":"inflate","channel":3,"ms":200}"#, "refused", "ms"),
        (r#"{"op":"inflate","channel":4,"ms":1001}"#, "refused", "ms"),
        (
            r#"{"op":"set","times_ms":[100,100,100,0,0,0,0,0,0]}"#,
            "refused",
            "times_ms",
        ),
        (
            r#"{"op":"set","times_ms":[0,0,0,0,0,0,0,0,2000]}"#,
            "refused",
            "times_ms[8]",
        ),
        // malformed
        ("{not json", "bad_request", "(body)"),
        (r#"{"op":"explode"}"#, "bad_request", "op"),
        (
            r#"{"op":"inflate","channel":9,"ms":10}"#,
            "bad_request",
            "channel",
        ),
        (
            r#"{"op":"inflate","channel":-1,"ms":10}"#,
            "bad_request",
            "channel",
        ),
        (
            r#"{"op":"inflate","channel":5,"ms":-10}"#,
            "bad_request",
            "ms",
        ),
        (
            r#"{"op":"inflate","channel":5,"ms":"NaN"}"#,
            "bad_request",
            "ms",
        ),
        (
            r#"{"op":"exhaust","channel":5,"ms":1e300}"#,
            "refused",
            "ms",
        ),
        (
            r#"{"op":"inflate","channel":5,"ms":1e300}"#,
            "refused",
            "ms",
        ),
        (
            r#"{"op":"set","times_ms":[0,0]}"#,
            "bad_request",
            "times_ms",
        ),
        (r#"{"op":"led","rgb":[0,0,300]}"#, "bad_request", "rgb[2]"),
    ];
    for (body, kind, field) in cases {
        let err = rig
            .command(body)
            .await
            .expect_err(&format!("{body} must be refused"));
        println!("{body} -> {err}");
        assert_eq!(err["error"], *kind, "{body}: {err}");
        let detail = err["detail"].as_str().unwrap();
        assert!(
            detail.contains(&format!("`{field}`")),
            "{body}: the detail must name `{field}`: {detail}"
        );
    }
    // Give the bench time to have moved, had anything reached it.
    tokio::time::sleep(std::time::Duration::from_millis(100)).await;
    assert_eq!(moves_since(&rig, t0), 0, "no valve moved");
    let s = rig.bench.snapshot();
    assert_eq!(s.state.latched, None);
    assert!((s.state.channels[3].fill.as_ms_f32() - 900.0).abs() < 0.2);
    // The service is still there and works.
    rig.command(r#"{"op":"exhaust","channel":3,"ms":900}"#)
        .await
        .unwrap();
    rig.command(r#"{"op":"inflate","channel":2,"ms":50}"#)
        .await
        .expect_err("still a third bladder");
    rig.command(r#"{"op":"set","times_ms":[0,0,50,0,0,0,0,0,0]}"#)
        .await
        .unwrap();
    let p = rig.bench.plant().clone();
    assert!(p.max_inflated_per_segment <= 2);
    assert_eq!(p.max_inflating_at_once, 1);
    rig.stop_gateway().await;
}
