//! The executor over the link against the real bench controller, in memory.

use super::*;
use crate::link::LinkConfig;
use paul_logic::{Config, Controller};
use paul_protocol::{ChannelMode, Limits, MAX_ENCODED_LEN};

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
        let bench = Controller::new(Config {
            assume_full_at_boot: false,
            ..Config::default()
        })
        .unwrap();
        let mut link = Link::new(LinkConfig::new(9, Limits::default(), 50), 77);
        link.opened(0);
        let mut r = Rig {
            link,
            exec: Executor::new(policy(), "/dev/test"),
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
    r.submit(
        2,
        ValveCommand::Set {
            times_ms: vec![250.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        },
    );
    r.run(1000);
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
    assert_eq!(r.result(3).as_ref().unwrap_err().error, ErrorKind::Latched);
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
