//! Timing and bookkeeping rules: exact durations, fill accounting and the
//! deflation factor, the one-inflation queue (all at once with the
//! limits' `fill_together`), replies, reports, counters.

use super::bench::{completions, Bench};
use crate::{Config, ConfigError, Controller, COMMAND_QUEUE_LEN};
use paul_protocol::{
    BenchMsg, ChannelMode::*, Fill, HostMsg, Limits, NakReason, Outcome, PROTOCOL_VERSION,
};

#[test]
fn config_is_validated() {
    let bad = Config {
        channels: 13,
        ..Config::default()
    };
    assert_eq!(Controller::new(bad).err(), Some(ConfigError::Channels(13)));
    let bad = Config {
        limits: Limits::uniform(1501),
        ..Config::default()
    };
    assert!(matches!(Controller::new(bad), Err(ConfigError::Limits(_))));
}

#[test]
fn hello_gets_ack_and_reply() {
    let mut b = Bench::new();
    let s = b.send(HostMsg::Hello {
        host: Default::default(),
        protocol: PROTOCOL_VERSION,
    });
    let out = b.drain();
    assert_eq!(out[0], BenchMsg::Ack { seq: s });
    assert!(
        matches!(out[1], BenchMsg::HelloReply { protocol: PROTOCOL_VERSION, channels: 9, limits, .. } if limits == Limits::default())
    );
    let s = b.send(HostMsg::Hello {
        host: Default::default(),
        protocol: PROTOCOL_VERSION + 1,
    });
    let out = b.drain();
    assert_eq!(
        out[0],
        BenchMsg::Nak {
            seq: s,
            reason: NakReason::ProtocolMismatch
        }
    );
    assert!(matches!(out[1], BenchMsg::HelloReply { .. }));
}

#[test]
fn timed_command_runs_exactly_its_duration() {
    for mode in [Inflate, Exhaust, Hold] {
        let mut b = Bench::new();
        let s = b.timed(3, mode, 137);
        let mut ticks_in_mode = 0;
        for _ in 0..300 {
            if b.mode(3) == mode {
                ticks_in_mode += 1;
            }
            b.tick(1);
        }
        assert_eq!(
            ticks_in_mode,
            137 + if mode == Hold { 300 - 137 } else { 0 }
        );
        assert_eq!(b.mode(3), Hold);
        let done = completions(&b.drain());
        assert_eq!(done.len(), 1);
        assert_eq!((done[0].seq, done[0].actual_ms), (s, 137));
        assert_eq!(done[0].outcome, Outcome::Done);
    }
}

#[test]
fn hold_keeps_fill_and_inflate_adds_one_per_ms() {
    let mut b = Bench::new();
    b.timed(1, Inflate, 250);
    b.tick(250);
    assert_eq!(b.fill(1), 2500);
    b.timed(1, Hold, 100);
    b.tick(300);
    assert_eq!(b.fill(1), 2500);
    assert_eq!(completions(&b.drain())[1].fill, Fill(2500));
}

#[test]
fn exhaust_is_slower_by_the_deflation_factor() {
    let mut b = Bench::new();
    b.timed(0, Inflate, 290);
    b.tick(290);
    b.timed(0, Exhaust, 200);
    b.tick(200);
    // 290 - 200 / 1.45 = 152.07 ms-eq, reported rounded up in tenths
    assert_eq!(b.fill(0), 1521);
    b.timed(0, Exhaust, 230);
    b.tick(220);
    assert_eq!(b.fill(0), 4); // 152.07 - 220 / 1.45 = 0.34
    b.tick(1);
    assert_eq!(b.fill(0), 0);
    b.timed(0, Exhaust, 500);
    b.tick(500);
    assert_eq!(b.fill(0), 0); // never below zero
}

#[test]
fn deflation_factor_is_configurable() {
    let mut b = Bench::new();
    let limits = Limits {
        deflation_milli: 2000,
        ..Limits::default()
    };
    b.send(HostMsg::SetLimits(limits));
    b.timed(5, Inflate, 100);
    b.tick(100);
    b.timed(5, Exhaust, 100);
    b.tick(100);
    assert_eq!(b.fill(5), 500);
}

#[test]
fn second_inflation_waits_its_turn() {
    let mut b = Bench::new();
    let s0 = b.timed(0, Inflate, 100);
    let s1 = b.timed(1, Inflate, 50);
    let s2 = b.timed(2, Exhaust, 30);
    let out = b.drain();
    assert!(out.contains(&BenchMsg::Ack { seq: s1 }));
    assert_eq!(
        (b.mode(0), b.mode(1), b.mode(2)),
        (Inflate, Exhaust, Exhaust)
    );
    assert_eq!(b.c.state().queued, 1);
    b.tick(99);
    assert_eq!(b.mode(1), Exhaust);
    b.tick(1);
    assert_eq!((b.mode(0), b.mode(1)), (Hold, Inflate));
    b.tick(50);
    assert_eq!(b.mode(1), Hold);
    let done = completions(&b.drain());
    let order: Vec<_> = done.iter().map(|c| (c.seq, c.actual_ms)).collect();
    assert_eq!(order, vec![(s2, 30), (s0, 100), (s1, 50)]);
    assert_eq!((b.fill(0), b.fill(1)), (1000, 500));
}

#[test]
fn bladders_fill_together_when_the_limits_allow_it() {
    let mut b = Bench::new();
    let together = Limits {
        fill_together: true,
        ..Limits::default()
    };
    b.send(HostMsg::SetLimits(together));
    // Two bladders of segment 0 (channels 0 and 1), one of segments 1 and 2.
    let s0 = b.timed(0, Inflate, 100);
    let s1 = b.timed(1, Inflate, 50);
    let s3 = b.timed(3, Inflate, 80);
    let s6 = b.timed(6, Inflate, 120);
    b.drain();
    let modes = |b: &Bench| [0, 1, 3, 6].map(|c| b.mode(c));
    assert_eq!(modes(&b), [Inflate; 4]);
    assert_eq!(b.c.state().queued, 0);
    b.tick(50);
    assert_eq!(modes(&b), [Inflate, Hold, Inflate, Inflate]);
    b.tick(30);
    assert_eq!(modes(&b), [Inflate, Hold, Hold, Inflate]);
    b.tick(40);
    assert_eq!(modes(&b), [Hold, Hold, Hold, Hold]);
    let done = completions(&b.drain());
    let order: Vec<_> = done.iter().map(|c| (c.seq, c.actual_ms)).collect();
    assert_eq!(order, vec![(s1, 50), (s3, 80), (s0, 100), (s6, 120)]);
    // Every open millisecond counted as full flow, in parallel or not.
    assert_eq!([0, 1, 3, 6].map(|c| b.fill(c)), [1000, 500, 800, 1200]);
}

#[test]
fn commands_on_one_channel_run_in_order() {
    let mut b = Bench::new();
    b.timed(4, Exhaust, 10);
    b.timed(4, Inflate, 20);
    assert_eq!(b.mode(4), Exhaust);
    b.tick(10);
    assert_eq!(b.mode(4), Inflate);
    b.tick(20);
    assert_eq!((b.mode(4), b.fill(4)), (Hold, 200));
}

#[test]
fn bad_arguments_and_full_queue_are_refused() {
    let mut b = Bench::new();
    let s = b.timed(9, Inflate, 10); // 9 channels: 0..=8
    assert_eq!(
        b.drain(),
        vec![BenchMsg::Nak {
            seq: s,
            reason: NakReason::BadChannel
        }]
    );
    let s = b.timed(0, Exhaust, 0);
    assert_eq!(
        b.drain(),
        vec![BenchMsg::Nak {
            seq: s,
            reason: NakReason::BadDuration
        }]
    );
    b.timed(0, Inflate, 10); // running, not queued
    for _ in 0..COMMAND_QUEUE_LEN {
        b.timed(1, Hold, 10);
    }
    assert_eq!(b.c.state().queued as usize, COMMAND_QUEUE_LEN - 1);
    b.timed(1, Hold, 10);
    let s = b.timed(2, Hold, 10);
    assert_eq!(
        b.drain().last(),
        Some(&BenchMsg::Nak {
            seq: s,
            reason: NakReason::QueueFull
        })
    );
}

#[test]
fn led_and_state_requests() {
    let mut b = Bench::new();
    b.send(HostMsg::Led { r: 1, g: 2, b: 3 });
    assert_eq!(b.c.led(), [1, 2, 3]);
    b.timed(8, Inflate, 20);
    b.tick(5);
    b.drain();
    let s = b.send(HostMsg::RequestState);
    let out = b.drain();
    assert_eq!(out[0], BenchMsg::Ack { seq: s });
    let BenchMsg::State(st) = out[1] else {
        panic!("expected State, got {:?}", out[1]);
    };
    assert_eq!(st.uptime_ms, 5);
    assert_eq!(st.channels[8].mode, Inflate);
    assert_eq!(st.channels[8].fill, Fill(50));
    assert_eq!(st.latched, None);
}

#[test]
fn periodic_state_reports() {
    let mut b = Bench::with(Config {
        assume_full_at_boot: false,
        state_period_ms: 100,
        ..Config::default()
    });
    b.tick(350);
    let states = b
        .drain()
        .iter()
        .filter(|m| matches!(m, BenchMsg::State(_)))
        .count();
    assert_eq!(states, 3);
}

#[test]
fn garbage_bytes_are_counted() {
    let mut b = Bench::silent();
    b.c.on_bytes(&[1, 2, 3, 0], 0);
    b.c.on_bytes(&[0x55; 300], 0);
    b.c.on_bytes(&[0], 0);
    let c = b.c.state().counters;
    assert_eq!((c.rx_corrupt, c.rx_dropped), (1, 1));
    assert_eq!(b.c.latched(), None); // garbage does not feed the watchdog
    b.tick(10_000);
    assert_eq!(b.c.latched(), None);
}

#[test]
fn missed_ticks_are_caught_up_and_backward_clock_ignored() {
    let mut b = Bench::new();
    b.timed(0, Inflate, 100);
    b.c.tick(60);
    assert_eq!(b.fill(0), 600);
    b.c.tick(30);
    assert_eq!(b.fill(0), 600);
    b.c.tick(100);
    assert_eq!((b.mode(0), b.fill(0)), (Hold, 1000));
}
