//! `[sim]`: the simulated rig's physical parameters (DESIGN §5).
//!
//! Every parameter is named, documented with where its value comes from (a
//! section of the paper in `seed/`, or an estimate and why), has a range, and
//! is refused at start when out of it. Missing fields take the defaults below;
//! unknown fields are refused.

use serde::{Deserialize, Serialize};

use super::{check_range, FieldError, RigConfig};

/// Physical parameters of the simulated arm and its air supply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimParams {
    /// Seed of every random draw of the simulator.
    pub seed: u64,
    /// Fixed integration step, ms (0.05 to 1: the physics runs at 1 kHz or finer).
    pub step_ms: f64,

    // --- air: valves and bladders ---
    /// Time constant of the supply flow rising after a 2/2 valve opens, ms.
    /// Estimate: SMC VDW20 response (≈ 10–15 ms) plus the pressure rise along
    /// ≈ 1 m of tube; chosen so that a restarted inflation falls short by
    /// about what the paper's transition factor 1.2 compensates (§4.3). The
    /// exhaust path's rise is `deflation_factor` times slower.
    pub valve_flow_rise_ms: f64,
    /// Conductance of one valve relative to the shared supply line. Two
    /// bladders inflated at once each get (1+ρ)/(1+2ρ) of a lone bladder's flow
    /// (0.7 for ρ = 0.75). Estimate; the paper only says parallel fills differ (§4.3).
    pub parallel_conductance_ratio: f64,
    /// Exhaust is this many times slower than inflation (1.45 at 1.2 bar, §4.3).
    /// This is the plant; `safety.deflation_factor` is the controller's compensation.
    pub deflation_factor: f64,
    /// A bladder holding more than this ruptures, ms-eq (§4.3: > 1500 ms in a row punctured).
    pub burst_limit_ms: f64,
    /// Leak rate of a ruptured or punctured bladder, fraction of its air per
    /// second. Estimate: a hole empties a bladder in about a second.
    pub puncture_leak_per_s: f64,
    /// Leak rate of an injected slow-leak fault, fraction per second. Estimate:
    /// a leaking seal loses a few percent a minute to a few percent a second (§5.3).
    pub slow_leak_per_s: f64,
    /// Relative standard deviation of the flow of one valve opening
    /// (repeatability). Estimate: gives the paper's few-mm repeatability (§5.3).
    pub flow_noise: f64,

    // --- chambers ---
    /// Chamber elongation at saturation (infinite fill), mm. Calibrated so that
    /// one segment bends about 40° at 1000 ms (§5 Bending Experiments).
    pub elongation_max_mm: f64,
    /// Fill at which the elongation reaches 63 % of its maximum, ms-eq.
    /// Calibrated to the bending curve's shape (§5 Bending Experiments).
    pub fill_saturation_ms: f64,
    /// Half-width of the chamber's play (backlash) at large fill, ms-eq; the
    /// play shrinks to zero at zero fill so an empty arm has no memory (§4.3
    /// hysteresis; the paper resets it by returning to zero). Estimate.
    pub chamber_play_ms: f64,
    /// Relative standard deviation of the per-bladder elongation gain
    /// (hand-moulded segments differ, §3.3 and §4.3). Estimate.
    pub bladder_gain_spread: f64,
    /// Distance of each chamber's centre from the segment axis, mm. Estimate
    /// from the 45 mm body with three bladders around the central tube (§3.1).
    pub chamber_offset_mm: f64,

    // --- geometry ---
    /// Length of a segment at rest, mm (§3.1).
    pub segment_length_mm: f64,
    /// Outer diameter of a segment, mm (§3.1).
    pub segment_diameter_mm: f64,
    /// Length of the rigid connector below each segment, mm (§5.1).
    pub connector_length_mm: f64,
    /// Length of the beacon rod below the last connector, mm (§5.1).
    pub rod_length_mm: f64,
    /// Distance of the red and blue spheres from the green one, mm. Estimate
    /// (the trihedron's size is not given; §4.1 figure).
    pub beacon_sphere_offset_mm: f64,
    /// Side of the cube the arm hangs in, mm (§5.1).
    pub cube_side_mm: f64,

    // --- masses ---
    /// Mass of one segment, g (§3.3).
    pub segment_mass_g: f64,
    /// Mass of one connector, g. Estimate: §5.1's ≈ 600 g arm minus 3 × 161 g
    /// segments and the beacon, shared by three connectors.
    pub connector_mass_g: f64,
    /// Mass of the beacon (rod, three spheres, LEDs), g. Estimate, see above.
    pub beacon_mass_g: f64,
    /// Payload hung at the tip, g (§5 Weight Carrying: 55, 90, 130, 155 g).
    pub payload_g: f64,

    // --- mechanics ---
    /// Effective bending stiffness EI of a segment with its chambers
    /// pressurised, N·mm². Calibrated so that two segments hanging below
    /// barely reduce a segment's bend (§5 Bending Experiments); the example
    /// `stiffness-tradeoff` of paul-sim prints what a softer arm gains in
    /// payload sensitivity and loses in bend.
    pub bending_stiffness_nmm2: f64,
    /// Natural frequency of the arm's swing, Hz. Estimate: a 0.4 m soft arm
    /// swings at 1–2 Hz; the paper sees a damped oscillation after each move (§5.3).
    pub natural_frequency_hz: f64,
    /// Damping ratio of the swing. Estimate: lightly damped, settling in
    /// about a second (§5.3).
    pub damping_ratio: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            seed: 0,
            step_ms: 1.0,
            valve_flow_rise_ms: 50.0,
            parallel_conductance_ratio: 0.75,
            deflation_factor: paul_protocol::paul::DEFLATION_FACTOR,
            burst_limit_ms: 1500.0,
            puncture_leak_per_s: 1.5,
            slow_leak_per_s: 0.02,
            flow_noise: 0.01,
            elongation_max_mm: 18.6,
            fill_saturation_ms: 800.0,
            chamber_play_ms: 15.0,
            bladder_gain_spread: 0.03,
            chamber_offset_mm: 12.0,
            segment_length_mm: 100.0,
            segment_diameter_mm: 45.0,
            connector_length_mm: 20.0,
            rod_length_mm: 30.0,
            beacon_sphere_offset_mm: 25.0,
            cube_side_mm: 500.0,
            segment_mass_g: 161.0,
            connector_mass_g: 25.0,
            beacon_mass_g: 42.0,
            payload_g: 0.0,
            bending_stiffness_nmm2: 7.0e5,
            natural_frequency_hz: 1.5,
            damping_ratio: 0.25,
        }
    }
}

impl SimParams {
    /// Checks every parameter against its range.
    pub fn validate(&self, rig: &RigConfig) -> Result<(), FieldError> {
        if rig.arm.bladders_per_segment < 3 {
            return Err(FieldError::new(
                "arm.bladders_per_segment",
                format!(
                    "the simulated arm needs at least 3 bladders per segment (constant-curvature \
                     bending), got {}",
                    rig.arm.bladders_per_segment
                ),
            ));
        }
        self.validate_ranges()
    }

    /// Checks every parameter against its range, without a rig file.
    pub fn validate_ranges(&self) -> Result<(), FieldError> {
        let ranges: [(&str, f64, f64, f64); 26] = [
            ("sim.step_ms", self.step_ms, 0.05, 1.0),
            (
                "sim.valve_flow_rise_ms",
                self.valve_flow_rise_ms,
                0.0,
                100.0,
            ),
            (
                "sim.parallel_conductance_ratio",
                self.parallel_conductance_ratio,
                0.0,
                10.0,
            ),
            ("sim.deflation_factor", self.deflation_factor, 1.0, 3.0),
            ("sim.burst_limit_ms", self.burst_limit_ms, 500.0, 5000.0),
            (
                "sim.puncture_leak_per_s",
                self.puncture_leak_per_s,
                0.05,
                20.0,
            ),
            ("sim.slow_leak_per_s", self.slow_leak_per_s, 0.0001, 1.0),
            ("sim.flow_noise", self.flow_noise, 0.0, 0.1),
            ("sim.elongation_max_mm", self.elongation_max_mm, 1.0, 50.0),
            (
                "sim.fill_saturation_ms",
                self.fill_saturation_ms,
                100.0,
                5000.0,
            ),
            ("sim.chamber_play_ms", self.chamber_play_ms, 0.0, 100.0),
            (
                "sim.bladder_gain_spread",
                self.bladder_gain_spread,
                0.0,
                0.2,
            ),
            ("sim.chamber_offset_mm", self.chamber_offset_mm, 3.0, 20.0),
            ("sim.segment_length_mm", self.segment_length_mm, 20.0, 300.0),
            (
                "sim.segment_diameter_mm",
                self.segment_diameter_mm,
                10.0,
                100.0,
            ),
            (
                "sim.connector_length_mm",
                self.connector_length_mm,
                0.0,
                100.0,
            ),
            ("sim.rod_length_mm", self.rod_length_mm, 0.0, 100.0),
            (
                "sim.beacon_sphere_offset_mm",
                self.beacon_sphere_offset_mm,
                5.0,
                100.0,
            ),
            ("sim.cube_side_mm", self.cube_side_mm, 200.0, 2000.0),
            ("sim.segment_mass_g", self.segment_mass_g, 10.0, 1000.0),
            ("sim.connector_mass_g", self.connector_mass_g, 0.0, 200.0),
            ("sim.beacon_mass_g", self.beacon_mass_g, 0.0, 200.0),
            ("sim.payload_g", self.payload_g, 0.0, 500.0),
            (
                "sim.bending_stiffness_nmm2",
                self.bending_stiffness_nmm2,
                1.0e4,
                1.0e8,
            ),
            (
                "sim.natural_frequency_hz",
                self.natural_frequency_hz,
                0.2,
                20.0,
            ),
            ("sim.damping_ratio", self.damping_ratio, 0.01, 2.0),
        ];
        for (field, value, lo, hi) in ranges {
            check_range(field, value, lo, hi)?;
        }
        if self.chamber_play_ms > self.fill_saturation_ms {
            return Err(FieldError::new(
                "sim.chamber_play_ms",
                format!(
                    "expected at most sim.fill_saturation_ms ({}), got {}",
                    self.fill_saturation_ms, self.chamber_play_ms
                ),
            ));
        }
        if 2.0 * self.chamber_offset_mm >= self.segment_diameter_mm {
            return Err(FieldError::new(
                "sim.chamber_offset_mm",
                format!(
                    "expected less than half of sim.segment_diameter_mm ({}), got {}",
                    self.segment_diameter_mm, self.chamber_offset_mm
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        SimParams::default().validate_ranges().unwrap();
    }

    #[test]
    fn out_of_range_names_the_field() {
        let p = SimParams {
            burst_limit_ms: 100.0,
            ..SimParams::default()
        };
        let e = p.validate_ranges().unwrap_err();
        assert_eq!(e.field, "sim.burst_limit_ms");
    }

    #[test]
    fn unknown_field_is_refused_and_missing_fields_default() {
        let e = toml::from_str::<SimParams>("seed = 3\nburst_limt_ms = 1500.0\n").unwrap_err();
        assert!(e.to_string().contains("burst_limt_ms"), "{e}");
        let p: SimParams = toml::from_str("seed = 3\npayload_g = 155.0\n").unwrap();
        assert_eq!(p.seed, 3);
        assert_eq!(p.payload_g, 155.0);
        assert_eq!(p.deflation_factor, 1.45);
    }

    #[test]
    fn deploy_sim_toml_documents_the_defaults() {
        let text = include_str!("../../../deploy/sim.toml");
        let rig = RigConfig::from_toml(text).expect("deploy/sim.toml is valid");
        let sim = rig.sim.expect("deploy/sim.toml has a [sim] section");
        assert_eq!(
            sim,
            SimParams {
                seed: sim.seed,
                ..SimParams::default()
            }
        );
    }
}
