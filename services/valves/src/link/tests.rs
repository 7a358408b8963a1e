//! The link state machine against the real bench controller, in memory.

use super::*;
use paul_logic::{Config, Controller};

struct Pair {
    link: Link,
    bench: Controller,
    now: u64,
    events: Vec<LinkEvent>,
}

impl Pair {
    fn new() -> Self {
        let bench = Controller::new(Config {
            assume_full_at_boot: false,
            ..Config::default()
        })
        .unwrap();
        let limits = Limits::default();
        let mut link = Link::new(LinkConfig::new(9, limits, 50), 1000);
        link.opened(0);
        let mut p = Pair {
            link,
            bench,
            now: 0,
            events: Vec::new(),
        };
        p.run(20);
        assert!(p.link.is_ready(), "{:?}", p.link.view().problem);
        p
    }

    /// Runs `ms` milliseconds, moving bytes both ways every ms.
    fn run(&mut self, ms: u64) {
        for _ in 0..ms {
            self.now += 1;
            self.bench.tick(self.now as u32);
            let mut buf = [0u8; MAX_ENCODED_LEN];
            while let Some(n) = self.bench.poll_transmit(&mut buf) {
                self.link.on_bytes(&buf[..n], self.now);
            }
            self.link.poll(self.now);
            let tx = self.link.take_tx();
            self.bench.on_bytes(&tx, self.now as u32);
            self.events.extend(self.link.take_events());
        }
    }
}

#[test]
fn handshake_then_a_timed_command_completes() {
    let mut p = Pair::new();
    p.link.submit(
        HostMsg::TimedCommand {
            channel: 3,
            mode: ChannelMode::Inflate,
            duration_ms: 40,
        },
        7,
        p.now,
    );
    p.run(60);
    assert!(p.events.contains(&LinkEvent::Acked(7)), "{:?}", p.events);
    let done = p
        .events
        .iter()
        .find_map(|e| match e {
            LinkEvent::Completed(7, c, inferred) => Some((*c, *inferred)),
            _ => None,
        })
        .expect("completed");
    assert_eq!(
        (done.0.actual_ms, done.0.outcome, done.1),
        (40, Outcome::Done, false)
    );
    assert!((p.link.view().fill_ms(3) - 40.0).abs() < 0.11);
}

#[test]
fn heartbeats_keep_the_bench_from_venting() {
    let mut p = Pair::new();
    p.run(2000);
    assert_eq!(p.bench.latched(), None);
}

#[test]
fn a_lost_completion_is_inferred_from_a_state() {
    let mut p = Pair::new();
    p.link.submit(
        HostMsg::TimedCommand {
            channel: 0,
            mode: ChannelMode::Inflate,
            duration_ms: 30,
        },
        9,
        p.now,
    );
    // Run until just before the end, then drop the bench's completion.
    p.run(30);
    for _ in 0..5 {
        p.now += 1;
        p.bench.tick(p.now as u32);
        let mut buf = [0u8; MAX_ENCODED_LEN];
        while let Some(n) = p.bench.poll_transmit(&mut buf) {
            let m = paul_protocol::decode_frame::<BenchMsg>(&mut buf[..n - 1]).unwrap();
            if !matches!(m.msg, BenchMsg::Completion(_)) {
                p.link.on_bytes(&buf[..n], p.now);
            }
        }
    }
    p.run(200);
    let inferred = p
        .events
        .iter()
        .any(|e| matches!(e, LinkEvent::Completed(9, c, true) if c.outcome == Outcome::Done));
    assert!(inferred, "{:?}", p.events);
}

#[test]
fn an_unprompted_hello_reply_means_a_reboot() {
    let mut p = Pair::new();
    p.run(1500);
    p.link.submit(
        HostMsg::TimedCommand {
            channel: 1,
            mode: ChannelMode::Inflate,
            duration_ms: 500,
        },
        4,
        p.now,
    );
    p.run(10);
    p.bench = Controller::new(Config {
        assume_full_at_boot: false,
        start_ms: p.now as u32,
        ..Config::default()
    })
    .unwrap();
    p.run(50);
    assert!(
        p.events.iter().any(|e| matches!(e, LinkEvent::Lost(4, _))),
        "{:?}",
        p.events
    );
    assert!(p.link.is_ready());
}
