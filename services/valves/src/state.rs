//! `<ns>/valves/state` and the command replies, built from the driver's
//! [`Snapshot`]: the [`ValveState`] of DESIGN §11, plus extra fields (the
//! nominal times, recent faults, link counters) that clients may ignore.

use paul_common::msg::{ChannelMode, ChannelState, ValveState};
use paul_protocol::ChannelMode as WireMode;
use serde_json::{json, Value};

use crate::driver::Snapshot;
use crate::exec::StepReport;
use crate::link::fault_text;

/// The public valve state.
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
                    match b.channels[c].mode {
                        WireMode::Hold => ChannelMode::Hold,
                        WireMode::Inflate => ChannelMode::Inflate,
                        WireMode::Exhaust => ChannelMode::Exhaust,
                    },
                    f64::from(b.channels[c].fill.as_ms_f32()),
                ),
                None => (ChannelMode::Hold, 0.0),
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
    }
}

/// The state as published: [`ValveState`] and the extra fields.
pub fn state_json(s: &Snapshot) -> Value {
    let mut v = serde_json::to_value(valve_state(s)).expect("state serialises");
    let b = s.view.state;
    let extra = json!({
        "times_ms": s.nominal,
        "port": s.port.display().to_string(),
        "problem": s.view.problem,
        "faults": s.view.faults,
        "bench": {
            "uptime_ms": b.map(|b| b.uptime_ms),
            "queued": b.map(|b| b.queued),
            "estop_input": b.map(|b| b.estop_input),
            "rx_corrupt": b.map(|b| b.counters.rx_corrupt),
            "rx_dropped": b.map(|b| b.counters.rx_dropped),
            "tx_dropped": b.map(|b| b.counters.tx_dropped),
        },
        "link": {
            "resends": s.view.resends,
            "rx_corrupt": s.view.rx_corrupt,
            "inferred_completions": s.view.inferred_completions,
            "handshakes": s.view.handshakes,
            "reconnects": s.reconnects,
        },
    });
    if let (Value::Object(m), Value::Object(e)) = (&mut v, extra) {
        m.extend(e);
    }
    v
}

/// A success reply: `{"ok":true,"state":…,"steps":[…]}`.
pub fn reply_json(s: &Snapshot, steps: &[StepReport]) -> Value {
    json!({ "ok": true, "state": state_json(s), "steps": steps })
}
