//! `paulctl valves`: drive the valve bench by hand, through the gateway
//! (`<ns>/valves/command`), and look at its state (`<ns>/valves/state`).
//!
//! Every actuation goes through the gateway, so the rig policy applies (two
//! bladders per segment, one inflation at a time, deflation and transition
//! factors, the budget). A command returns when the bench has finished it.
//! While another tool holds the valves (a campaign, the motion service) the
//! gateway refuses actuation with `busy`, naming the holder: the command
//! prints that and exits non-zero; `estop` always works, and `state` shows
//! the holder.

use std::time::Duration;

use paul_common::msg::{ValveCommand, ValveHold, ValveReply, ValveState, ValveStep};
use paul_common::Keys;

use paul_common::alive::require_alive;
use paul_common::query::query;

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
        /// Channel, 3 × segment + bladder (segment 0 at the base).
        channel: usize,
        /// Milliseconds of inflation to take out.
        ms: f64,
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Go to these inflation times (one per channel, ms) from where the arm
    /// is, under the rig policy: e.g. `set 200 0 150 0 0 0 0 0 0`.
    Set {
        /// Inflation times, ms, one per channel (channel 3 × segment + bladder).
        #[arg(required = true, num_args = 1.., allow_negative_numbers = true)]
        times_ms: Vec<f64>,
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Vent every channel at once (does not latch).
    Vent {
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// E-stop: vent every channel and latch until `rearm`.
    Estop,
    /// Clear a latched fault (after a heartbeat loss, an e-stop, …).
    Rearm {
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Beacon LED brightness, 0–255 each.
    Led {
        /// Red sphere's LED, 0–255.
        r: u8,
        /// Green sphere's LED, 0–255.
        g: u8,
        /// Blue sphere's LED, 0–255.
        b: u8,
        /// Print the gateway's JSON reply instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Print the valve state.
    State {
        /// Keep printing every state published.
        #[arg(long)]
        watch: bool,
        /// Print the state as JSON.
        #[arg(long)]
        json: bool,
    },
}

impl ValvesCmd {
    /// The `<ns>/valves/command` request, for the commands that send one.
    pub fn request(&self) -> Option<ValveCommand> {
        Some(match self {
            ValvesCmd::Inflate { channel, ms, .. } => ValveCommand::Inflate {
                channel: *channel,
                ms: *ms,
            },
            ValvesCmd::Exhaust { channel, ms, .. } => ValveCommand::Exhaust {
                channel: *channel,
                ms: *ms,
            },
            ValvesCmd::Set { times_ms, .. } => ValveCommand::Set {
                times_ms: times_ms.clone(),
            },
            ValvesCmd::Vent { .. } => ValveCommand::VentAll,
            ValvesCmd::Rearm { .. } => ValveCommand::Rearm,
            ValvesCmd::Led { r, g, b, .. } => ValveCommand::Led { rgb: [*r, *g, *b] },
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
    if !matches!(cmd, ValvesCmd::Estop) {
        require_alive(session, keys, "valves").await?;
    }
    if let Some(body) = cmd.request() {
        let reply: ValveReply =
            query(session, &keys.valves_command(), &body, COMMAND_TIMEOUT).await?;
        if as_json {
            println!("{}", serde_json::to_string_pretty(&reply)?);
        } else {
            print!("{}", format_steps(&reply.steps));
            print!("{}", format_state(&reply.state));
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
                let state: ValveState = serde_json::from_slice(&sample.payload().to_bytes())?;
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
pub fn format_steps(steps: &[ValveStep]) -> String {
    let mut out = String::new();
    for s in steps {
        out.push_str(&format!(
            "  ran: channel {} {} {} ms (bench: {} ms{})\n",
            s.channel,
            s.mode.as_str(),
            s.ms,
            s.actual_ms,
            if s.inferred { ", inferred" } else { "" }
        ));
    }
    out
}

/// A valve state as a small table for a person at the rig.
pub fn format_state(state: &ValveState) -> String {
    let mut out = String::new();
    out.push_str(&format!(
        "bench {} ({}){}\n",
        if state.connected {
            "connected"
        } else {
            "NOT CONNECTED"
        },
        state.port,
        match &state.latched_fault {
            Some(f) => format!(", LATCHED: {f} (paulctl valves rearm)"),
            None => String::new(),
        }
    ));
    if let Some(p) = &state.problem {
        out.push_str(&format!("  problem: {p}\n"));
    }
    if let Some(h) = &state.hold {
        out.push_str(&format_hold(h, paul_common::now_ns()));
    }
    out.push_str("  ch seg  mode     fill ms  budget left  at ms\n");
    let per_segment = paul_common::config::ArmSection::default().bladders_per_segment;
    for (c, ch) in state.channels.iter().enumerate() {
        let at = state
            .times_ms
            .get(c)
            .map(|t| format!("{t:.0}"))
            .unwrap_or_default();
        out.push_str(&format!(
            "  {c:>2} {:>3}  {:<7} {:>8.1} {:>12.1}  {at:>5}\n",
            c / per_segment,
            ch.mode.as_str(),
            ch.fill_ms,
            ch.budget_left_ms,
        ));
    }
    if !state.faults.is_empty() {
        out.push_str(&format!("  recent faults: {}\n", state.faults.join("; ")));
    }
    out
}

/// Who holds the valves, one line (`now_ns` on the wall clock).
pub fn format_hold(h: &ValveHold, now_ns: u64) -> String {
    let what = if h.what.is_empty() {
        String::new()
    } else {
        format!(" ({})", h.what)
    };
    let since_s = now_ns.saturating_sub(h.since_ns) as f64 / 1e9;
    format!(
        "  HELD by {}{what} for {since_s:.0} s (lease: {:.1} s left); others' commands are refused\n",
        h.holder,
        h.expires_in_ms / 1e3
    )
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
        let wire = |args: &[&str]| serde_json::to_string(&parse(args).request()).unwrap();
        assert_eq!(
            wire(&["inflate", "4", "250"]),
            r#"{"op":"inflate","channel":4,"ms":250.0}"#
        );
        assert_eq!(
            wire(&["exhaust", "0", "10.5"]),
            r#"{"op":"exhaust","channel":0,"ms":10.5}"#
        );
        assert_eq!(
            wire(&["set", "100", "0", "-1"]),
            r#"{"op":"set","times_ms":[100.0,0.0,-1.0]}"#
        );
        assert_eq!(wire(&["vent"]), r#"{"op":"vent_all"}"#);
        assert_eq!(wire(&["rearm"]), r#"{"op":"rearm"}"#);
        assert_eq!(
            wire(&["led", "255", "0", "9"]),
            r#"{"op":"led","rgb":[255,0,9]}"#
        );
        assert_eq!(parse(&["state", "--watch"]).request(), None);
        assert_eq!(parse(&["estop"]).request(), None);
        assert!(Cli::try_parse_from(["valves", "led", "256", "0", "0"]).is_err());
    }

    #[test]
    fn state_table_shows_what_a_person_needs() {
        let s: ValveState = serde_json::from_str(
            r#"{
            "stamp_ns": 1, "connected": false, "latched_fault": "heartbeat lost",
            "port": "/dev/paul-bench", "problem": "end of file: the bench was unplugged",
            "channels": [{"mode":"inflate","fill_ms":120.0,"budget_left_ms":880.0},
                         {"mode":"hold","fill_ms":0.0,"budget_left_ms":1000.0}],
            "times_ms": [120.0, 0.0], "faults": ["heartbeat lost"]
        }"#,
        )
        .unwrap();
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
        let steps: Vec<ValveStep> =
            serde_json::from_str(r#"[{"channel":2,"mode":"exhaust","ms":145,"actual_ms":145}]"#)
                .unwrap();
        let steps = format_steps(&steps);
        assert!(steps.contains("channel 2 exhaust 145 ms"), "{steps}");
    }

    #[test]
    fn state_table_shows_the_holder() {
        let s: ValveState = serde_json::from_str(
            r#"{"stamp_ns": 1, "connected": true, "port": "/dev/paul-bench", "channels": [],
            "hold": {"holder": "campaign c-3", "what": "uniform campaign, 1200 samples",
                     "since_ns": 1000000000, "expires_in_ms": 2400.0}}"#,
        )
        .unwrap();
        let line = format_hold(s.hold.as_ref().unwrap(), 13_000_000_000);
        assert_eq!(
            line,
            "  HELD by campaign c-3 (uniform campaign, 1200 samples) for 12 s (lease: 2.4 s \
             left); others' commands are refused\n"
        );
        assert!(format_state(&s).contains("HELD by campaign c-3"));
        let free = format_state(&ValveState::default());
        assert!(!free.contains("HELD"), "{free}");
    }
}
