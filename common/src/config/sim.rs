//! `[sim]`: the simulated rig's physical parameters (DESIGN §5).
//!
//! Placeholder: the simulated-rig work fills this in. Every parameter is named,
//! documented, has a range, and is refused at start when out of it.

use serde::{Deserialize, Serialize};

use super::{FieldError, RigConfig};

/// Physical parameters of the simulated arm, valves and cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// Seed of every random draw of the simulator.
    #[serde(default)]
    pub seed: u64,
    /// Simulated seconds per wall-clock second (1 to 50).
    #[serde(default = "one")]
    pub time_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            seed: 0,
            time_scale: 1.0,
        }
    }
}

impl SimParams {
    /// Checks every parameter against its range.
    pub fn validate(&self, _rig: &RigConfig) -> Result<(), FieldError> {
        super::check_range("sim.time_scale", self.time_scale, 1.0, 50.0)
    }
}
