//! The simulated arm: valve modes in, truth out.
//!
//! [`Arm`] owns the bladders, chambers and mechanics of an arm of 1–4
//! segments of 3 bladders, hung from the rig origin (z up, arm toward −z).
//! Channel `c = 3 * segment + bladder`, segment 0 at the base; bladder `b` of
//! every segment sits at azimuth 120°·b counter-clockwise from rig +x seen
//! from above, and inflating it bends the segment away from that side.
//! Drive it with [`Arm::set_valves`] and [`Arm::step`] / [`Arm::advance`];
//! read [`Arm::truth`], [`Arm::spheres`], [`Arm::backbone`].

use std::time::Duration;

use nalgebra::UnitQuaternion;
use paul_common::config::SimParams;
use paul_common::geometry::{beacon_orientation, quat_wxyz};
use paul_common::msg::{SegmentTruth, SimTruth, Spheres};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use super::bladder::{parallel_share, Bladder};
use super::chamber::Chamber;
use super::dynamics::{chain, Body, Chain, Mechanics, MAX_SEGMENTS};
use super::ChannelMode;
use paul_common::backbone::{axis_angle_deg, centre_line, curvature_from_lengths, V3};

/// Bladders per segment of the simulated arm.
pub use paul_protocol::paul::BLADDERS_PER_SEGMENT;

/// A segment's bend (the truth's per-segment entry).
pub type SegmentState = SegmentTruth;

/// Why the arm refused a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArmError {
    #[error("expected 1 to {MAX_SEGMENTS} segments, got {0}")]
    Segments(usize),
    #[error("sim parameter `{field}`: {expected}")]
    Params { field: String, expected: String },
    #[error("expected one valve mode per channel ({expected}), got {got}")]
    ValveCount { expected: usize, got: usize },
    #[error("channel {channel} does not exist (the arm has {channels})")]
    Channel { channel: usize, channels: usize },
    #[error("a step must last more than 0 and at most 1 ms, got {0} s")]
    Step(f64),
}

/// A fault injected at run time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fault {
    /// The bladder is holed: it leaks at `puncture_leak_per_s` from now on.
    Puncture { channel: usize },
    /// A slow leak of `per_s` of its air per second (`None`: `slow_leak_per_s`; 0 stops it).
    SlowLeak { channel: usize, per_s: Option<f64> },
}

/// The simulated arm.
#[derive(Debug, Clone)]
pub struct Arm {
    p: SimParams,
    body: Body,
    azimuths: [f64; BLADDERS_PER_SEGMENT],
    bladders: Vec<Bladder>,
    chambers: Vec<Chamber>,
    mech: Mechanics,
    quasi_static: bool,
    rng: ChaCha8Rng,
    time_s: f64,
}

impl Arm {
    /// A straight arm at rest, every valve holding, bladders empty.
    pub fn new(params: &SimParams, segments: usize) -> Result<Self, ArmError> {
        if !(1..=MAX_SEGMENTS).contains(&segments) {
            return Err(ArmError::Segments(segments));
        }
        params.validate_ranges().map_err(|e| ArmError::Params {
            field: e.field,
            expected: e.expected,
        })?;
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let n = segments * BLADDERS_PER_SEGMENT;
        let gains = Normal::new(1.0, params.bladder_gain_spread).expect("validated spread");
        let chambers = (0..n)
            .map(|_| Chamber::new(gains.sample(&mut rng).clamp(0.5, 1.5)))
            .collect();
        // local frame = rig (x, −y, −z), so rig azimuth +120°·b is local −120°·b
        let step = 2.0 * std::f64::consts::PI / BLADDERS_PER_SEGMENT as f64;
        let azimuths = [0.0, -step, -2.0 * step];
        Ok(Self {
            p: params.clone(),
            body: Body::new(params),
            azimuths,
            bladders: vec![Bladder::default(); n],
            chambers,
            mech: Mechanics::new(segments, params.segment_length_mm),
            quasi_static: false,
            rng,
            time_s: 0.0,
        })
    }

    /// The parameters the arm was built with (payload as currently set).
    pub fn params(&self) -> &SimParams {
        &self.p
    }

    /// Number of segments.
    pub fn segments(&self) -> usize {
        self.mech.k.len()
    }

    /// Number of valve channels.
    pub fn channels(&self) -> usize {
        self.bladders.len()
    }

    /// Simulated time since start, s.
    pub fn sim_time_s(&self) -> f64 {
        self.time_s
    }

    /// Quasi-static mode: skip the swing and hold the arm at equilibrium after
    /// every step or advance (exact for settled poses, much faster).
    pub fn set_quasi_static(&mut self, on: bool) {
        self.quasi_static = on;
    }

    /// Sets every channel's valve mode.
    pub fn set_valves(&mut self, modes: &[ChannelMode]) -> Result<(), ArmError> {
        if modes.len() != self.channels() {
            return Err(ArmError::ValveCount {
                expected: self.channels(),
                got: modes.len(),
            });
        }
        for (b, m) in self.bladders.iter_mut().zip(modes) {
            b.set_mode(*m, &self.p, &mut self.rng);
        }
        Ok(())
    }

    /// Sets one channel's valve mode.
    pub fn set_valve(&mut self, channel: usize, mode: ChannelMode) -> Result<(), ArmError> {
        self.check(channel)?;
        self.bladders[channel].set_mode(mode, &self.p, &mut self.rng);
        Ok(())
    }

    /// Every channel's valve mode.
    pub fn valves(&self) -> Vec<ChannelMode> {
        self.bladders.iter().map(Bladder::mode).collect()
    }

    /// Hangs `grams` at the tip (0 removes it).
    pub fn set_payload_g(&mut self, grams: f64) {
        self.p.payload_g = grams.max(0.0);
        self.body = Body::new(&self.p);
    }

    /// Sets the relative std of each valve opening's flow, from the next
    /// opening on (validated by the caller: 0 to 0.1, as `sim.flow_noise`).
    pub fn set_flow_noise(&mut self, relative: f64) {
        self.p.flow_noise = relative.max(0.0);
    }

    /// Injects a fault.
    pub fn inject(&mut self, fault: Fault) -> Result<(), ArmError> {
        match fault {
            Fault::Puncture { channel } => {
                self.check(channel)?;
                self.bladders[channel].puncture();
            }
            Fault::SlowLeak { channel, per_s } => {
                self.check(channel)?;
                let rate = per_s.unwrap_or(self.p.slow_leak_per_s);
                self.bladders[channel].set_slow_leak(rate);
            }
        }
        Ok(())
    }

    fn check(&self, channel: usize) -> Result<(), ArmError> {
        if channel < self.channels() {
            Ok(())
        } else {
            Err(ArmError::Channel {
                channel,
                channels: self.channels(),
            })
        }
    }

    /// Integrates one step of `dt_s` seconds (at most 1 ms).
    pub fn step(&mut self, dt_s: f64) -> Result<(), ArmError> {
        if !(dt_s > 0.0 && dt_s <= 1e-3 + 1e-12) {
            return Err(ArmError::Step(dt_s));
        }
        self.step_air(dt_s);
        self.step_body(dt_s);
        Ok(())
    }

    /// Integrates `duration` in fixed steps of at most `step_ms`.
    pub fn advance(&mut self, duration: Duration) {
        let total = duration.as_secs_f64();
        if total <= 0.0 {
            return;
        }
        let n = (total / (self.p.step_ms * 1e-3) - 1e-9).ceil().max(1.0) as usize;
        let dt = total / n as f64;
        for _ in 0..n {
            self.step_air(dt);
            if !self.quasi_static {
                self.step_body(dt);
            }
        }
        if self.quasi_static {
            self.mech.relax(&self.body);
        }
    }

    /// Jumps the mechanics to the equilibrium it would settle to, at rest.
    pub fn relax(&mut self) {
        self.mech.relax(&self.body);
    }

    fn step_air(&mut self, dt: f64) {
        let inflating = self
            .bladders
            .iter()
            .filter(|b| b.mode() == ChannelMode::Inflate)
            .count();
        let share = parallel_share(inflating, self.p.parallel_conductance_ratio);
        let mut changed = [false; MAX_SEGMENTS];
        for (i, (b, c)) in self.bladders.iter_mut().zip(&mut self.chambers).enumerate() {
            let before = b.fill_ms();
            b.step(dt * 1e3, share, &self.p);
            if b.fill_ms() != before {
                c.update(b.fill_ms(), &self.p);
                changed[i / BLADDERS_PER_SEGMENT] = true;
            }
        }
        let mut lengths = [0.0; BLADDERS_PER_SEGMENT];
        for s in (0..self.segments()).filter(|&s| changed[s]) {
            for (i, l) in lengths.iter_mut().enumerate() {
                let c = &self.chambers[s * BLADDERS_PER_SEGMENT + i];
                *l = self.p.segment_length_mm + c.elongation_mm(&self.p);
            }
            let (k, len) =
                curvature_from_lengths(&lengths, &self.azimuths, self.p.chamber_offset_mm);
            self.mech.k_free[s] = k;
            self.mech.len[s] = len;
        }
        self.time_s += dt;
    }

    fn step_body(&mut self, dt: f64) {
        if self.quasi_static {
            self.mech.relax(&self.body);
        } else {
            self.mech.step(&self.body, dt);
        }
    }

    /// Air in each bladder, ms-equivalents.
    pub fn fills_ms(&self) -> Vec<f64> {
        self.bladders.iter().map(Bladder::fill_ms).collect()
    }

    /// One bladder's state.
    pub fn bladder(&self, channel: usize) -> Option<&Bladder> {
        self.bladders.get(channel)
    }

    /// Channels that burst or were punctured.
    pub fn punctured(&self) -> Vec<usize> {
        (0..self.channels())
            .filter(|&c| self.bladders[c].is_punctured())
            .collect()
    }

    /// Frames along the arm now.
    pub fn chain(&self) -> Chain {
        chain(&self.body, &self.mech.k, &self.mech.len)
    }

    /// Tip position (the green sphere's centre), mm.
    pub fn tip_mm(&self) -> V3 {
        self.chain().tip.pos
    }

    /// The beacon's three sphere centres, mm. At rest red is +x and blue +y
    /// of green, so the beacon orientation is the identity.
    pub fn spheres(&self) -> Spheres {
        let tip = self.chain().tip;
        let s = self.p.beacon_sphere_offset_mm;
        Spheres {
            green: tip.pos,
            red: tip.point(&[s, 0.0, 0.0]),
            blue: tip.point(&[0.0, -s, 0.0]),
        }
    }

    /// The beacon's orientation, as the triangulator computes it from the spheres.
    pub fn orientation(&self) -> UnitQuaternion<f64> {
        beacon_orientation(&self.spheres()).expect("the beacon's spheres are never collinear")
    }

    /// Each segment's bend, base first.
    pub fn segment_states(&self) -> Vec<SegmentState> {
        let c = self.chain();
        (0..self.segments())
            .map(|j| {
                let k = self.mech.k[j];
                let kappa = (k[0] * k[0] + k[1] * k[1]).sqrt();
                SegmentTruth {
                    curvature_per_mm: kappa,
                    // local φ = atan2(−k_x, k_y); the rig sees −φ (local y = rig −y)
                    bend_azimuth_deg: if kappa > 0.0 {
                        -(-k[0]).atan2(k[1]).to_degrees()
                    } else {
                        0.0
                    },
                    bend_deg: axis_angle_deg(&c.seg_base[j].rot, &c.seg_end[j].rot),
                    length_mm: self.mech.len[j],
                }
            })
            .collect()
    }

    /// Radius of the arm's body (segments and connectors), mm.
    pub fn body_radius_mm(&self) -> f64 {
        0.5 * self.p.segment_diameter_mm
    }

    /// The body's centre line from the base to the end of the last connector,
    /// `points_per_segment` (≥ 2) points along each segment's arc (both ends
    /// included); the thin beacon rod runs on from the last point to green.
    pub fn backbone(&self, points_per_segment: usize) -> Vec<V3> {
        centre_line(
            self.p.connector_length_mm,
            &self.mech.k,
            &self.mech.len,
            points_per_segment,
        )
    }

    /// The ground truth now, stamped `stamp_ns` (wall clock).
    pub fn truth(&self, stamp_ns: u64) -> SimTruth {
        let spheres = self.spheres();
        SimTruth {
            stamp_ns,
            sim_time_s: self.time_s,
            fills_ms: self.fills_ms(),
            position_mm: spheres.green,
            quaternion_wxyz: quat_wxyz(&self.orientation()),
            spheres_mm: spheres,
            payload_g: self.p.payload_g,
            punctured: self.punctured(),
            led_rgb: [255, 255, 255],
            occluded: Vec::new(),
            segments: self.segment_states(),
            board: None,
        }
    }
}
