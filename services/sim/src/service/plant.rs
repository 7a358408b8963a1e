//! The simulated arm as the emulated bench's plant: every simulated
//! millisecond the bench's valve outputs set the bladders' valves and the arm
//! takes one 1 ms step. Also the run-time faults that live outside the arm
//! (occluded spheres) and the beacon LED command, both carried in the truth.

use std::collections::BTreeSet;

use paul_common::msg::{BoardTruth, ChannelMode, Occlusion, SimTruth};
use paul_emulator::{Outputs, Plant};

use paul_twin::physics::Arm;

/// Faults the service keeps itself (the arm keeps punctures and leaks).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    pub occluded: BTreeSet<Occlusion>,
    /// Slow leaks injected, by channel, with their rate.
    pub leaking: Vec<(usize, f64)>,
    /// The calibration board, while it is shown.
    pub board: Option<BoardTruth>,
}

/// The arm driven by the bench.
pub struct ArmPlant {
    pub arm: Arm,
    pub led: [u8; 3],
    modes: Vec<ChannelMode>,
}

impl ArmPlant {
    pub fn new(arm: Arm) -> Self {
        let modes = vec![ChannelMode::Hold; arm.channels()];
        Self {
            arm,
            led: [0, 0, 0],
            modes,
        }
    }

    /// The truth now, with the LED command and the occlusions.
    pub fn truth(&self, stamp_ns: u64, faults: &Faults) -> SimTruth {
        let mut t = self.arm.truth(stamp_ns);
        t.led_rgb = self.led;
        t.occluded = faults.occluded.iter().cloned().collect();
        t.board = faults.board;
        t
    }
}

impl Plant for ArmPlant {
    fn apply(&mut self, _now_ms: u64, outputs: &Outputs) {
        self.led = outputs.led;
        let mut changed = false;
        for (slot, m) in self.modes.iter_mut().zip(outputs.modes()) {
            changed |= slot != m;
            *slot = *m;
        }
        if changed {
            // Lengths match by construction (one mode per arm channel).
            let _ = self.arm.set_valves(&self.modes);
        }
        let _ = self.arm.step(1e-3);
    }
}
