//! `paulctl valves`: drive the valve bench by hand, through the gateway
//! (`<ns>/valves/command`), and look at its state (`<ns>/valves/state`).
//!
//! Every actuation goes through the gateway, so the rig policy applies (two
//! bladders per segment, one inflation at a time, deflation and transition
//! factors, the budget). A command returns when the bench has finished it.

use std::time::Duration;

use paul_common::Keys;
use serde_json::{json, Value};

use crate::query::query_json;

/// How long a command may take (a `set` runs its steps one after another;
/// the gateway itself gives up after 60 s).
const COMMAND_TIMEOUT: Duration = Duration::from_secs(75);

/// A valve-bench command.
#[derive(Debug, Clone, PartialEq, clap::Subcommand)]
pub enum ValvesCmd {
    /// Inflate one bladder for MS milliseconds.
    Inflate {
        /// Channel, 3 × segment + bladder (segment 0 at the base).
        channel: usize,
        /// Inflation time, ms.
        ms: f64,
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Exhaust one bladder by MS milliseconds of inflation (the valve stays
    /// open MS × the deflation factor).
    Exhaust {
        channel: usize,
        ms: f64,
        #[arg(long)]
        json: bool,
    },
    /// Go to these inflation times (one per channel, ms) from where the arm
    /// is, under the rig policy: e.g. `set 200 0 150 0 0 0 0 0 0`.
    Set {
        #[arg(required = true, num_args = 1.., allow_negative_numbers = true)]
        times_ms: Vec<f64>,
        #[arg(long)]
        json: bool,
    },
    /// Vent every channel at once (does not latch).
    Vent {
        #[arg(long)]
        json: bool,
    },
    /// E-stop: vent every channel and latch until `rearm`.
    Estop,
    /// Clear a latched fault (after a heartbeat loss, an e-stop, …).
    Rearm {
        #[arg(long)]
        json: bool,
    },
    /// Beacon LED brightness, 0–255 each.
    Led {
        r: u8,
        g: u8,
        b: u8,
        #[arg(long)]
        json: bool,
    },
    /// Print the valve state.
    State {
        /// Keep printing every state published.
        #[arg(long)]
        watch: bool,
        #[arg(long)]
        json: bool,
    },
}

impl ValvesCmd {
    /// The `<ns>/valves/command` body, for the commands that send one.
    pub fn request(&self) -> Option<Value> {
        Some(match self {
            ValvesCmd::Inflate { channel, ms, .. } => {
                json!({"op": "inflate", "channel": channel, "ms": ms})
            }
            ValvesCmd::Exhaust { channel, ms, .. } => {
                json!({"op": "exhaust", "channel": channel, "ms": ms})
            }
            ValvesCmd::Set { times_ms, .. } => json!({"op": "set", "times_ms": times_ms}),
            ValvesCmd::Vent { .. } => json!({"op": "vent_all"}),
            ValvesCmd::Rearm { .. } => json!({"op": "rearm"}),
            ValvesCmd::Led { r, g, b, .. } => json!({"op": "led", "rgb": [r, g, b]}),
            ValvesCmd::Estop | ValvesCmd::State { .. } => return None,
        })
    }

    fn wants_json(&self) -> bool {
        match self {
            ValvesCmd::Inflate { json, .. }
            | ValvesCmd::Exhaust { json, .. }
            | ValvesCmd::Set { json, .. }
            | ValvesCmd::Vent { json }
            | ValvesCmd::Rearm { json }
            | ValvesCmd::Led { json, .. }
            | ValvesCmd::State { json, .. } => *json,
            ValvesCmd::Estop => false,
        }
    }
}

/// Runs one `paulctl valves` command.
pub async fn run(cmd: ValvesCmd, session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    let as_json = cmd.wants_json();
    if let Some(body) = cmd.request() {
        let reply = query_json(session, &keys.valves_command(), &body, COMMAND_TIMEOUT).await?;
        if as_json {
            println!("{}", serde_json::to_string_pretty(&reply)?);
        } else {
            print!("{}", format_steps(&reply["steps"]));
            print!("{}", format_state(&reply["state"]));
        }
        return Ok(());
    }
    match cmd {
        ValvesCmd::Estop => {
            // An e-stop must not be dropped under congestion nor wait behind
            // other traffic (a put is `Drop` and `Data` priority by default).
            session
                .put(keys.valves_estop(), "{}")
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .priority(zenoh::qos::Priority::RealTime)
                .express(true)
                .await
                .map_err(|e| anyhow::anyhow!("cannot send the e-stop: {e}"))?;
            println!(
                "e-stop sent on {}: the bench vents and latches; `paulctl valves rearm` to clear",
                keys.valves_estop()
            );
        }
        ValvesCmd::State { watch, .. } => {
            let key = keys.valves_state();
            let sub = session
                .declare_subscriber(&key)
                .await
                .map_err(|e| anyhow::anyhow!("cannot subscribe to {key}: {e}"))?;
            loop {
                let sample = tokio::time::timeout(Duration::from_secs(5), sub.recv_async())
                    .await
                    .map_err(|_| {
                        anyhow::anyhow!("no state on {key} within 5 s: is paul-valves running?")
                    })?
                    .map_err(|e| anyhow::anyhow!("{e}"))?;
                let state: Value = serde_json::from_slice(&sample.payload().to_bytes())?;
                if as_json {
                    println!("{}", serde_json::to_string(&state)?);
                } else {
                    print!("{}", format_state(&state));
                }
                if !watch {
                    break;
                }
            }
        }
        _ => unreachable!("every other command sends a request"),
    }
    Ok(())
}

/// The steps a command ran, one line each.
pub fn format_steps(steps: &Value) -> String {
    let mut out = String::new();
    for s in steps.as_array().into_iter().flatten() {
        out.push_str(&format!(
            "  ran: channel {} {} {} ms (bench: {} ms{})\n",
            s["channel"],
            s["mode"].as_str().unwrap_or("?"),
            s["ms"],
            s["actual_ms"],
            if s["inferred"] == true {
                ", inferred"
            } else {
                ""
            }
        ));
    }
    out
}

/// A valve state as a small table for a person at the rig.
pub fn format_state(state: &Value) -> String {
    let mut out = String::new();
    let connected = state["connected"] == true;
    out.push_str(&format!(
        "bench {} ({}){}\n",
        if connected {
            "connected"
        } else {
            "NOT CONNECTED"
        },
        state["port"].as_str().unwrap_or("?"),
        match state["latched_fault"].as_str() {
            Some(f) => format!(", LATCHED: {f} (paulctl valves rearm)"),
            None => String::new(),
        }
    ));
    if let Some(p) = state["problem"].as_str() {
        out.push_str(&format!("  problem: {p}\n"));
    }
    out.push_str("  ch seg  mode     fill ms  budget left  at ms\n");
    let times = state["times_ms"].as_array();
    for (c, ch) in state["channels"]
        .as_array()
        .into_iter()
        .flatten()
        .enumerate()
    {
        let at = times
            .and_then(|t| t.get(c))
            .and_then(Value::as_f64)
            .map(|t| format!("{t:.0}"))
            .unwrap_or_default();
        out.push_str(&format!(
            "  {c:>2} {:>3}  {:<7} {:>8.1} {:>12.1}  {at:>5}\n",
            c / 3,
            ch["mode"].as_str().unwrap_or("?"),
            ch["fill_ms"].as_f64().unwrap_or(0.0),
            ch["budget_left_ms"].as_f64().unwrap_or(0.0),
        ));
    }
    if let Some(f) = state["faults"].as_array().filter(|f| !f.is_empty()) {
        let list: Vec<&str> = f.iter().filter_map(Value::as_str).collect();
        out.push_str(&format!("  recent faults: {}\n", list.join("; ")));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: ValvesCmd,
    }

    fn parse(args: &[&str]) -> ValvesCmd {
        Cli::try_parse_from(std::iter::once("valves").chain(args.iter().copied()))
            .unwrap()
            .cmd
    }

    #[test]
    fn commands_become_the_gateways_requests() {
        assert_eq!(
            parse(&["inflate", "4", "250"]).request(),
            Some(json!({"op":"inflate","channel":4,"ms":250.0}))
        );
        assert_eq!(
            parse(&["exhaust", "0", "10.5"]).request(),
            Some(json!({"op":"exhaust","channel":0,"ms":10.5}))
        );
        assert_eq!(
            parse(&["set", "100", "0", "-1"]).request(),
            Some(json!({"op":"set","times_ms":[100.0,0.0,-1.0]}))
        );
        assert_eq!(parse(&["vent"]).request(), Some(json!({"op":"vent_all"})));
        assert_eq!(parse(&["rearm"]).request(), Some(json!({"op":"rearm"})));
        assert_eq!(
            parse(&["led", "255", "0", "9"]).request(),
            Some(json!({"op":"led","rgb":[255,0,9]}))
        );
        assert_eq!(parse(&["state", "--watch"]).request(), None);
        assert_eq!(parse(&["estop"]).request(), None);
        assert!(Cli::try_parse_from(["valves", "led", "256", "0", "0"]).is_err());
    }

    #[test]
    fn state_table_shows_what_a_person_needs() {
        let s = json!({
            "stamp_ns": 1, "connected": false, "latched_fault": "heartbeat lost",
            "port": "/dev/paul-bench", "problem": "end of file: the bench was unplugged",
            "channels": [{"mode":"inflate","fill_ms":120.0,"budget_left_ms":880.0},
                         {"mode":"hold","fill_ms":0.0,"budget_left_ms":1000.0}],
            "times_ms": [120.0, 0.0], "faults": ["heartbeat lost"]
        });
        let t = format_state(&s);
        assert!(
            t.contains("NOT CONNECTED") && t.contains("LATCHED: heartbeat lost"),
            "{t}"
        );
        assert!(t.contains("unplugged"), "{t}");
        assert!(
            t.contains("inflate") && t.contains("120.0") && t.contains("880.0"),
            "{t}"
        );
        let steps = format_steps(&json!([{"channel":2,"mode":"exhaust","ms":145,"actual_ms":145}]));
        assert!(steps.contains("channel 2 exhaust 145 ms"), "{steps}");
    }
}
