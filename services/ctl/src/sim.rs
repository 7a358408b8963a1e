//! `paulctl sim`: fault injection and payload changes on the simulated rig
//! (`<ns>/sim/control`), and a look at its ground truth (`<ns>/sim/truth`).

use std::time::Duration;

use paul_common::msg::{SimControl, SimFaults, SimTruth, Sphere};
use paul_common::Keys;

use paul_common::alive::require_alive;
use paul_common::query::query;

/// What to do to the simulated rig.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum SimCmd {
    /// Hole a bladder: it leaks from now on (cannot be undone but by a restart).
    Puncture {
        /// Channel, 3 × segment + bladder (segment 0 at the base).
        channel: usize,
    },
    /// Give a bladder a slow leak.
    Leak {
        /// Channel, 3 × segment + bladder (segment 0 at the base).
        channel: usize,
        /// Fraction of its air lost per second (0 stops the leak; default: the rig file's).
        #[arg(long)]
        per_s: Option<f64>,
    },
    /// Hide one beacon sphere from one camera.
    Occlude {
        /// Camera name, e.g. cam0.
        camera: String,
        /// green, red or blue.
        sphere: Sphere,
    },
    /// Show a hidden sphere again.
    Reveal {
        /// Camera name, e.g. cam0.
        camera: String,
        /// green, red or blue.
        sphere: Sphere,
    },
    /// Hang a payload at the tip, grams (0 removes it).
    Payload {
        /// The payload's mass, grams (0 removes it).
        grams: f64,
    },
    /// Set the relative std of each valve opening's flow (0 to 0.1; 0 makes
    /// every opening alike, the rig file's `sim.flow_noise` is the default).
    FlowNoise {
        /// The relative std, 0 to 0.1.
        relative: f64,
    },
    /// List the faults in force.
    Faults,
    /// Print one ground-truth sample.
    Truth,
}

impl SimCmd {
    fn control(&self) -> Option<SimControl> {
        Some(match self.clone() {
            SimCmd::Puncture { channel } => SimControl::Puncture { channel },
            SimCmd::Leak { channel, per_s } => SimControl::Leak { channel, per_s },
            SimCmd::Occlude { camera, sphere } => SimControl::Occlude { camera, sphere },
            SimCmd::Reveal { camera, sphere } => SimControl::Reveal { camera, sphere },
            SimCmd::Payload { grams } => SimControl::Payload { grams },
            SimCmd::FlowNoise { relative } => SimControl::FlowNoise { relative },
            SimCmd::Faults => SimControl::Faults,
            SimCmd::Truth => return None,
        })
    }
}

/// Runs one `paulctl sim` command and prints its answer as JSON.
pub async fn run(cmd: SimCmd, session: &zenoh::Session, keys: &Keys) -> anyhow::Result<()> {
    match cmd.control() {
        Some(control) => {
            require_alive(session, keys, "sim").await?;
            let reply: SimFaults = query(
                session,
                &keys.sim_control(),
                &control,
                Duration::from_secs(5),
            )
            .await?;
            println!("{}", serde_json::to_string_pretty(&reply)?);
        }
        None => {
            let sub = session
                .declare_subscriber(keys.sim_truth())
                .await
                .map_err(|e| anyhow::anyhow!("cannot subscribe to {}: {e}", keys.sim_truth()))?;
            let sample = tokio::time::timeout(Duration::from_secs(5), sub.recv_async())
                .await
                .map_err(|_| {
                    anyhow::anyhow!(
                        "no truth on {} within 5 s: is paul-sim running?",
                        keys.sim_truth()
                    )
                })?
                .map_err(|e| anyhow::anyhow!("{e}"))?;
            let truth: SimTruth = serde_json::from_slice(&sample.payload().to_bytes())?;
            println!("{}", serde_json::to_string_pretty(&truth)?);
        }
    }
    Ok(())
}
