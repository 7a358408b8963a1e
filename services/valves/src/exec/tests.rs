//! The executor over the link against the real bench controller, in memory.

use super::*;
use crate::link::LinkConfig;
use paul_logic::{Config, Controller};
use paul_protocol::{ChannelMode, MAX_ENCODED_LEN};

struct Rig {
    link: Link,
    exec: Executor,
    bench: Controller,
    now: u64,
    done: Vec<(JobId, JobResult)>,
    /// (ms, channel modes) every ms.
    trace: Vec<[ChannelMode; 12]>,
}

fn policy() -> Policy {
    Policy::paper()
}

impl Rig {
    fn new() -> Rig {
        Rig::with(policy())
    }

    /// A rig whose bench gets `policy`'s limits.
    fn with(policy: Policy) -> Rig {
        let bench = Controller::new(Config {
            assume_full_at_boot: false,
            ..Config::default()
        })
        .unwrap();
        let limits = policy.safety.bench_limits();
        let mut link = Link::new(LinkConfig::new(9, limits, 50), 77);
        link.opened(0);
        let mut r = Rig {
            link,
            exec: Executor::new(policy, "/dev/test"),
            bench,
            now: 0,
            done: Vec::new(),
            trace: Vec::new(),
        };
        r.run(20);
        assert!(r.link.is_ready());
        r
    }

    fn run(&mut self, ms: u64) {
        for _ in 0..ms {
            self.now += 1;
            self.bench.tick(self.now as u32);
            self.trace.push(self.bench.outputs());
            let mut buf = [0u8; MAX_ENCODED_LEN];
            while let Some(n) = self.bench.poll_transmit(&mut buf) {
                self.link.on_bytes(&buf[..n], self.now);
            }
            self.link.poll(self.now);
            let ev = self.link.take_events();
            self.exec.on_events(ev, &mut self.link, self.now);
            let tx = self.link.take_tx();
            self.bench.on_bytes(&tx, self.now as u32);
            self.done.extend(self.exec.take_finished());
        }
    }

    fn submit(&mut self, id: JobId, cmd: ValveCommand) {
        self.exec.submit(id, cmd, &mut self.link, self.now);
        let tx = self.link.take_tx();
        self.bench.on_bytes(&tx, self.now as u32);
        self.done.extend(self.exec.take_finished());
    }

    /// Submits a `set` to `times_ms` and runs `ms`.
    fn set(&mut self, id: JobId, times_ms: &[f64], ms: u64) {
        let times_ms = times_ms.to_vec();
        self.submit(id, ValveCommand::Set { times_ms });
        self.run(ms);
    }

    fn result(&self, id: JobId) -> &JobResult {
        &self
            .done
            .iter()
            .find(|(i, _)| *i == id)
            .expect("finished")
            .1
    }
}

#[test]
fn set_exhausts_first_then_inflates_one_after_another() {
    let mut r = Rig::new();
    r.submit(
        1,
        ValveCommand::Set {
            times_ms: vec![200.0, 300.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        },
    );
    r.run(600);
    assert!(r.result(1).is_ok(), "{:?}", r.result(1));
    assert_eq!(r.exec.nominal()[..2], [200.0, 300.0]);
    let start = r.trace.len();
    // Swap channel 1 for channel 2 in segment 0 and raise channel 0.
    r.set(2, &[250.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1000);
    let steps = r.result(2).as_ref().unwrap();
    let got: Vec<_> = steps.iter().map(|s| (s.channel, s.mode, s.ms)).collect();
    assert_eq!(
        got,
        vec![
            (1, ChannelMode::Exhaust, 435),
            (0, ChannelMode::Inflate, 60),
            (2, ChannelMode::Inflate, 100)
        ]
    );
    // Channel 2 never inflated while channel 1 still exhausted, and never
    // two inflating at once.
    let trace = &r.trace[start..];
    let first_inflate = trace
        .iter()
        .position(|m| m.contains(&ChannelMode::Inflate))
        .unwrap();
    assert!(trace[..first_inflate]
        .iter()
        .any(|m| m[1] == ChannelMode::Exhaust));
    assert!(trace[first_inflate..]
        .iter()
        .all(|m| m[1] != ChannelMode::Exhaust || m[2] != ChannelMode::Inflate));
    assert!(trace
        .iter()
        .all(|m| m.iter().filter(|&&x| x == ChannelMode::Inflate).count() <= 1));
    assert_eq!(r.exec.nominal()[..3], [250.0, 0.0, 100.0]);
}

#[test]
fn set_fills_together_when_the_rig_file_allows_it() {
    let mut p = policy();
    p.safety.fill_together = true;
    let mut r = Rig::with(p);
    let start = r.trace.len();
    r.set(
        1,
        &[200.0, 300.0, 0.0, 250.0, 0.0, 0.0, 0.0, 100.0, 150.0],
        1200,
    );
    let steps = r.result(1).as_ref().unwrap();
    let mut got: Vec<_> = steps
        .iter()
        .map(|s| (s.channel, s.ms, s.actual_ms))
        .collect();
    got.sort();
    assert_eq!(
        got,
        vec![
            (0, 200, 200),
            (1, 300, 300),
            (3, 250, 250),
            (7, 100, 100),
            (8, 150, 150)
        ]
    );
    let trace = &r.trace[start..];
    let inflating = |m: &[ChannelMode; 12], seg: usize| {
        (0..3)
            .filter(|b| m[seg * 3 + b] == ChannelMode::Inflate)
            .count()
    };
    // Both of segment 0's bladders and the other segments' at once.
    assert!(trace
        .iter()
        .any(|m| inflating(m, 0) == 2 && inflating(m, 2) == 2));
    // The longest inflation (300 ms) sets the time, not the sum (1000 ms).
    let first = trace
        .iter()
        .position(|m| m.contains(&ChannelMode::Inflate))
        .unwrap();
    let last = trace
        .iter()
        .rposition(|m| m.contains(&ChannelMode::Inflate))
        .unwrap();
    assert_eq!(last + 1 - first, 300);
    assert_eq!(
        r.exec.nominal(),
        [200.0, 300.0, 0.0, 250.0, 0.0, 0.0, 0.0, 100.0, 150.0]
    );
    // The bench's estimates: every open ms one full-flow ms.
    let s = r.bench.state();
    for (c, want) in [(0, 2000), (1, 3000), (3, 2500), (7, 1000), (8, 1500)] {
        assert_eq!(s.channels[c].fill.0, want, "channel {c}");
    }
}

#[test]
fn vent_all_cuts_a_running_plan_short() {
    let mut r = Rig::new();
    r.submit(
        1,
        ValveCommand::Inflate {
            channel: 0,
            ms: 500.0,
        },
    );
    r.run(100);
    r.submit(2, ValveCommand::VentAll);
    r.run(50);
    assert_eq!(r.result(1).as_ref().unwrap_err().error, ErrorKind::Vented);
    assert!(r.result(2).is_ok());
    assert!(r.bench.outputs()[..9]
        .iter()
        .all(|&m| m == ChannelMode::Exhaust));
    assert_eq!(r.exec.nominal()[0], 0.0);
}

#[test]
fn latched_and_disconnected_refuse_without_sending() {
    let mut r = Rig::new();
    r.exec.estop(&mut r.link, r.now);
    r.run(50);
    assert!(r.bench.latched().is_some());
    r.submit(
        3,
        ValveCommand::Inflate {
            channel: 0,
            ms: 10.0,
        },
    );
    r.run(5);
    assert_eq!(r.result(3).as_ref().unwrap_err().error, ErrorKind::Estopped);
    r.link.closed("unplugged");
    r.submit(
        4,
        ValveCommand::Inflate {
            channel: 0,
            ms: 10.0,
        },
    );
    let e = r.result(4).as_ref().unwrap_err();
    assert_eq!(e.error, ErrorKind::Disconnected);
    assert!(
        e.detail.contains("/dev/test") && e.detail.contains("unplugged"),
        "{e:?}"
    );
}
