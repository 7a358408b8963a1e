//! The safety property over random command streams: whatever the host sends
//! (valid, corrupted, resent, out of order, garbage between), with random
//! ticks and e-stop toggles, no fill estimate passes its budget, no two
//! channels inflate at once (unless the limits' `fill_together` lets
//! them), no estimate falls below a plant's true fill (the
//! inflate valves open at once sharing the supply), nothing inflates while
//! latched, every delivered
//! frame gets exactly one answer, finished commands ran exactly as asked,
//! and the budget safety net never has to act.

use super::bench::Bench;
use crate::Config;
use paul_protocol::{
    encode, BenchMsg, ChannelMode, HostMsg, Limits, Outcome, MAX_CHANNELS, MAX_ENCODED_LEN,
};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum SeqChoice {
    Next,
    /// Resend the frame sent this many frames ago.
    Resend(usize),
    Random(u16),
}

#[derive(Debug, Clone)]
enum Action {
    Send {
        msg: HostMsg,
        seq: SeqChoice,
        /// Flip this bit of the encoded frame (it must then be ignored).
        flip: Option<usize>,
    },
    Garbage(Vec<u8>),
    Tick(u32),
    EStop(bool),
}

fn mode() -> impl Strategy<Value = ChannelMode> {
    prop_oneof![
        3 => Just(ChannelMode::Inflate),
        2 => Just(ChannelMode::Exhaust),
        1 => Just(ChannelMode::Hold),
    ]
}

fn limits() -> impl Strategy<Value = Limits> {
    (
        proptest::array::uniform12(prop_oneof![0u16..1600, Just(1500), Just(1501)]),
        prop_oneof![5u16..1100, Just(300)],
        prop_oneof![900u16..3000, Just(1450)],
        any::<bool>(),
    )
        .prop_map(|(budget_ms, hb, d, together)| Limits {
            budget_ms,
            heartbeat_timeout_ms: hb,
            deflation_milli: d,
            fill_together: together,
        })
}

fn msg() -> impl Strategy<Value = HostMsg> {
    prop_oneof![
        12 => (prop_oneof![3 => 0u8..3, 2 => prop::sample::select(vec![0u8, 1, 3, 4, 6]), 1 => 0u8..10], mode(), 0u16..700).prop_map(|(channel, mode, duration_ms)| {
            HostMsg::TimedCommand { channel, mode, duration_ms }
        }),
        4 => Just(HostMsg::Heartbeat),
        2 => Just(HostMsg::Rearm),
        1 => Just(HostMsg::VentAll),
        1 => Just(HostMsg::EStop),
        1 => Just(HostMsg::RequestState),
        1 => any::<(u8, u8, u8)>().prop_map(|(r, g, b)| HostMsg::Led { r, g, b }),
        1 => limits().prop_map(HostMsg::SetLimits),
        1 => Just(HostMsg::Hello { host: Default::default(), protocol: paul_protocol::PROTOCOL_VERSION }),
    ]
}

fn action() -> impl Strategy<Value = Action> {
    let seq = prop_oneof![
        8 => Just(SeqChoice::Next),
        2 => (1usize..8).prop_map(SeqChoice::Resend),
        1 => any::<u16>().prop_map(SeqChoice::Random),
    ];
    prop_oneof![
        20 => (msg(), seq, proptest::option::weighted(0.1, 0usize..2000))
            .prop_map(|(msg, seq, flip)| Action::Send { msg, seq, flip }),
        2 => proptest::collection::vec(any::<u8>(), 0..100).prop_map(Action::Garbage),
        12 => (1u32..40).prop_map(Action::Tick),
        1 => (250u32..1500).prop_map(Action::Tick),
        1 => any::<bool>().prop_map(Action::EStop),
    ]
}

struct Run {
    b: Bench,
    sent: Vec<(u16, HostMsg)>,
    delivered: usize,
    answers: usize,
}

impl Run {
    fn check(&mut self) {
        self.b.check_invariants();
        for m in self.b.drain() {
            match m {
                BenchMsg::Ack { .. } | BenchMsg::Nak { .. } => self.answers += 1,
                BenchMsg::Completion(c) => {
                    assert_eq!(c.outcome == Outcome::Done, c.actual_ms == c.requested_ms);
                    assert!(c.actual_ms <= c.requested_ms);
                }
                BenchMsg::State(s) => {
                    let l = self.b.c.limits();
                    for c in 0..MAX_CHANNELS {
                        assert!(s.channels[c].fill.0 <= l.budget_ms[c] * 10);
                    }
                    assert_eq!(s.counters.tx_dropped, 0);
                }
                BenchMsg::Fault { code, .. } => {
                    // the admission check alone must keep fills in budget
                    assert_ne!(code, paul_protocol::FaultCode::BudgetOverrun);
                }
                BenchMsg::HelloReply { .. } => {}
            }
        }
    }

    fn apply(&mut self, action: Action) {
        match action {
            Action::Send { msg, seq, flip } => {
                let (seq, msg) = match seq {
                    SeqChoice::Next => {
                        self.b.seq = self.b.seq.wrapping_add(1);
                        (self.b.seq, msg)
                    }
                    SeqChoice::Resend(k) if k <= self.sent.len() => self.sent[self.sent.len() - k],
                    SeqChoice::Resend(_) => (self.b.seq, msg),
                    SeqChoice::Random(s) => (s, msg),
                };
                self.sent.push((seq, msg));
                let mut buf = [0u8; MAX_ENCODED_LEN + 1];
                let mut n = encode(&msg, seq, &mut buf).unwrap();
                match flip {
                    Some(bit) if bit < n * 8 => {
                        buf[bit / 8] ^= 1 << (bit % 8);
                        buf[n] = 0; // in case the delimiter itself was hit
                        n += 1;
                    }
                    _ => self.delivered += 1,
                }
                self.b.c.on_bytes(&buf[..n], self.b.now);
            }
            Action::Garbage(mut bytes) => {
                bytes.push(0);
                self.b.c.on_bytes(&bytes, self.b.now);
            }
            Action::Tick(ms) => {
                for _ in 0..ms {
                    self.b.tick(1);
                    self.check();
                }
            }
            Action::EStop(active) => self.b.c.estop_input(active),
        }
        self.check();
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(10_000))]

    #[test]
    fn bench_stays_safe_whatever_the_host_sends(
        full in proptest::bool::weighted(0.3),
        together in any::<bool>(),
        keepalive in proptest::bool::weighted(0.7),
        actions in proptest::collection::vec(action(), 1..40),
    ) {
        let mut b = Bench::with(Config {
            assume_full_at_boot: full,
            state_period_ms: 50,
            limits: Limits { fill_together: together, ..Limits::default() },
            ..Config::default()
        });
        b.keepalive = keepalive;
        let mut run = Run { b, sent: Vec::new(), delivered: 0, answers: 0 };
        for a in actions {
            run.apply(a);
        }
        prop_assert_eq!(run.answers, run.delivered + run.b.frames_sent);
    }
}
