//! `<ns>/valves/state` and the command replies, built from the driver's
//! [`Snapshot`]: the [`ValveState`] of DESIGN §11 with its extra fields (the
//! nominal times, recent faults, bench and link counters).

use paul_common::msg::{
    BenchCounters, ChannelState, LinkCounters, ValveReply, ValveState, ValveStep,
};

use crate::driver::Snapshot;
use crate::link::fault_text;

/// The valve state as published.
pub fn valve_state(s: &Snapshot) -> ValveState {
    let bench = s.view.state;
    let budget = |c: usize| {
        s.view
            .limits
            .map(|l| f64::from(l.budget_ms[c]).min(s.budget_ms))
            .unwrap_or(s.budget_ms)
    };
    let channels = (0..s.channels)
        .map(|c| {
            let (mode, fill) = match bench {
                Some(b) => (
                    b.channels[c].mode,
                    f64::from(b.channels[c].fill.as_ms_f32()),
                ),
                None => (Default::default(), 0.0),
            };
            ChannelState {
                mode,
                fill_ms: fill,
                budget_left_ms: (budget(c) - fill).max(0.0),
            }
        })
        .collect();
    ValveState {
        stamp_ns: paul_common::now_ns(),
        connected: s.view.ready,
        latched_fault: bench
            .and_then(|b| b.latched)
            .map(|f| fault_text(f).to_string()),
        channels,
        times_ms: s.nominal.clone(),
        port: s.port.display().to_string(),
        problem: s.view.problem.clone(),
        faults: s.view.faults.iter().cloned().collect(),
        bench: bench.map(|b| BenchCounters {
            uptime_ms: b.uptime_ms,
            queued: b.queued,
            estop_input: b.estop_input,
            rx_corrupt: b.counters.rx_corrupt,
            rx_dropped: b.counters.rx_dropped,
            tx_dropped: b.counters.tx_dropped,
        }),
        link: LinkCounters {
            resends: s.view.resends,
            rx_corrupt: s.view.rx_corrupt,
            inferred_completions: s.view.inferred_completions,
            handshakes: s.view.handshakes,
            reconnects: s.reconnects,
        },
        // The service adds the hold ([`crate::hold`]).
        hold: None,
    }
}

/// A success reply: the state after the request and the steps it ran.
pub fn valve_reply(s: &Snapshot, steps: Vec<ValveStep>) -> ValveReply {
    ValveReply {
        ok: true,
        state: valve_state(s),
        steps,
    }
}
