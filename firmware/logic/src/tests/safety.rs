//! Safety rules: budgets and their limits, heartbeat loss, e-stop input and
//! host e-stop, the latch and `Rearm`, venting, the budget safety net.

use super::bench::{completions, Bench};
use crate::Config;
use paul_protocol::{
    BenchMsg, ChannelMode::*, FaultCode, HostMsg, Limits, NakReason, Outcome,
    DEFAULT_HEARTBEAT_TIMEOUT_MS,
};

#[test]
fn boot_vents_and_assumes_full() {
    let mut b = Bench::with(Config {
        state_period_ms: 0,
        ..Config::default()
    });
    assert!(b.c.outputs()[..9].iter().all(|&m| m == Exhaust));
    assert_eq!(b.c.outputs()[9], Hold);
    assert_eq!(b.fill(0), 10_000);
    let s = b.timed(0, Inflate, 1);
    assert!(b.drain().contains(&BenchMsg::Nak {
        seq: s,
        reason: NakReason::BudgetExceeded
    }));
    b.tick(1450);
    assert_eq!(b.fill(0), 0);
    let s = b.timed(0, Inflate, 1);
    assert!(b.drain().contains(&BenchMsg::Ack { seq: s }));
}

#[test]
fn inflation_past_budget_is_refused_with_fault() {
    let mut b = Bench::new();
    b.timed(2, Inflate, 600);
    let s = b.timed(2, Inflate, 401); // 600 pending + 401 > 1000
    let out = b.drain();
    assert!(out.contains(&BenchMsg::Nak {
        seq: s,
        reason: NakReason::BudgetExceeded
    }));
    assert!(out.contains(&BenchMsg::Fault {
        code: FaultCode::BudgetRefused,
        channel: Some(2)
    }));
    assert_eq!(b.c.latched(), None);
    let s = b.timed(2, Inflate, 400); // exactly reaches the budget: fine
    assert!(b.drain().contains(&BenchMsg::Ack { seq: s }));
    b.tick(1000);
    assert_eq!(b.fill(2), 10_000);
    b.drain();
    b.timed(2, Inflate, 1);
    assert!(matches!(
        b.drain()[0],
        BenchMsg::Nak {
            reason: NakReason::BudgetExceeded,
            ..
        }
    ));
    assert_eq!(b.mode(2), Hold);
}

#[test]
fn budget_limits_are_capped_and_checked() {
    let mut b = Bench::new();
    for (limits, expect) in [
        (Limits::uniform(1501), Some(NakReason::BadLimits)),
        (Limits::uniform(1500), None),
        (Limits::uniform(200), None),
    ] {
        let s = b.send(HostMsg::SetLimits(limits));
        let want = match expect {
            Some(reason) => BenchMsg::Nak { seq: s, reason },
            None => BenchMsg::Ack { seq: s },
        };
        assert_eq!(b.drain(), vec![want]);
    }
    assert_eq!(b.c.limits().budget_ms[0], 200);
    b.timed(0, Inflate, 150);
    b.drain();
    // busy while a command runs
    let s = b.send(HostMsg::SetLimits(Limits::default()));
    assert_eq!(
        b.drain()[0],
        BenchMsg::Nak {
            seq: s,
            reason: NakReason::Busy
        }
    );
    b.tick(150);
    b.drain();
    // a budget below the current fill is refused
    let s = b.send(HostMsg::SetLimits(Limits::uniform(100)));
    assert_eq!(
        b.drain()[0],
        BenchMsg::Nak {
            seq: s,
            reason: NakReason::BadLimits
        }
    );
    let s = b.timed(0, Inflate, 51);
    assert_eq!(
        b.drain()[0],
        BenchMsg::Nak {
            seq: s,
            reason: NakReason::BudgetExceeded
        }
    );
}

#[test]
fn heartbeat_timeout_vents_at_the_default_timeout_and_latches() {
    let timeout = DEFAULT_HEARTBEAT_TIMEOUT_MS;
    let mut b = Bench::silent();
    let s = b.timed(0, Inflate, 500);
    b.timed(6, Hold, 500);
    b.tick(u32::from(timeout) - 1);
    assert_eq!(b.mode(0), Inflate);
    b.tick(1);
    assert!(b.c.outputs()[..9].iter().all(|&m| m == Exhaust));
    assert_eq!(b.c.latched(), Some(FaultCode::HeartbeatTimeout));
    let out = b.drain();
    assert!(out.contains(&BenchMsg::Fault {
        code: FaultCode::HeartbeatTimeout,
        channel: None
    }));
    let done = completions(&out);
    assert_eq!(done[0].seq, s);
    assert_eq!(done[0].actual_ms, timeout);
    assert_eq!(
        done[0].outcome,
        Outcome::Faulted(FaultCode::HeartbeatTimeout)
    );
    assert_eq!(done.len(), 2);
}

#[test]
fn heartbeats_keep_the_bench_alive() {
    let mut b = Bench::silent();
    b.timed(0, Inflate, 900);
    // Each a millisecond short of the timeout, for longer than the inflation.
    let every = u32::from(DEFAULT_HEARTBEAT_TIMEOUT_MS) - 1;
    for _ in 0..=2000 / every {
        b.tick(every);
        b.send(HostMsg::Heartbeat);
    }
    assert_eq!(b.c.latched(), None);
    assert_eq!(b.fill(0), 9000);
}

#[test]
fn configured_heartbeat_timeout() {
    let mut b = Bench::silent();
    let limits = Limits {
        heartbeat_timeout_ms: 50,
        ..Limits::default()
    };
    b.send(HostMsg::SetLimits(limits));
    b.tick(49);
    assert_eq!(b.c.latched(), None);
    b.tick(1);
    assert_eq!(b.c.latched(), Some(FaultCode::HeartbeatTimeout));
}

#[test]
fn host_estop_latches_until_rearm() {
    let mut b = Bench::new();
    b.timed(0, Inflate, 100);
    b.tick(10);
    b.send(HostMsg::EStop);
    assert_eq!(b.c.latched(), Some(FaultCode::HostEStop));
    assert_eq!(b.mode(0), Exhaust);
    b.drain();
    for mode in [Inflate, Exhaust, Hold] {
        let s = b.timed(0, mode, 10);
        assert_eq!(
            b.drain(),
            vec![BenchMsg::Nak {
                seq: s,
                reason: NakReason::Latched
            }]
        );
    }
    let s = b.send(HostMsg::Rearm);
    assert_eq!(b.drain(), vec![BenchMsg::Ack { seq: s }]);
    assert_eq!(b.c.latched(), None);
    assert_eq!(b.mode(0), Exhaust); // still venting until commanded
    let s = b.timed(0, Inflate, 10);
    assert_eq!(b.drain(), vec![BenchMsg::Ack { seq: s }]);
    assert_eq!(b.mode(0), Inflate);
}

#[test]
fn estop_input_latches_and_blocks_rearm() {
    let mut b = Bench::new();
    b.timed(7, Inflate, 100);
    b.c.estop_input(true);
    assert_eq!(b.c.latched(), Some(FaultCode::EStopInput));
    assert_eq!(b.mode(7), Exhaust);
    b.drain();
    let s = b.send(HostMsg::Rearm);
    assert_eq!(
        b.drain(),
        vec![BenchMsg::Nak {
            seq: s,
            reason: NakReason::EStopActive
        }]
    );
    b.c.estop_input(true);
    b.c.estop_input(false);
    assert_eq!(b.c.latched(), Some(FaultCode::EStopInput));
    b.send(HostMsg::Rearm);
    assert_eq!(b.c.latched(), None);
}

#[test]
fn vent_all_aborts_without_latching() {
    let mut b = Bench::new();
    let s0 = b.timed(0, Inflate, 100);
    let s1 = b.timed(1, Inflate, 100);
    b.tick(40);
    b.send(HostMsg::VentAll);
    let done = completions(&b.drain());
    let got: Vec<_> = done
        .iter()
        .map(|c| (c.seq, c.actual_ms, c.outcome))
        .collect();
    assert_eq!(
        got,
        vec![(s0, 40, Outcome::Vented), (s1, 0, Outcome::Vented)]
    );
    assert!(b.c.outputs()[..9].iter().all(|&m| m == Exhaust));
    assert_eq!(b.c.latched(), None);
}

#[test]
fn budget_overrun_safety_net_latches() {
    let mut b = Bench::new();
    b.timed(0, Inflate, 100);
    b.c.fills.set_units(0, 1000 * 1450); // estimate jumps to the budget
    b.tick(1);
    assert_eq!(b.c.latched(), Some(FaultCode::BudgetOverrun));
    assert_eq!(b.mode(0), Exhaust);
}
