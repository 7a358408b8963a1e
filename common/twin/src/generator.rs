//! A dataset straight from the physics, no cameras: the paper's sampling
//! (§4.3) — random times below `t_max_ms`, at most two bladders per segment,
//! inflated one after another (or together, as the rig file's
//! `safety.fill_together` lets the bench), settle, measure, vent back to
//! zero — with the
//! true beacon plus configurable measurement noise. Samples come out of an
//! iterator ([`Generator`]) so any sink (the MCAP writer, a publisher) can
//! take them; every one is marked [`SampleSource::Generated`].

use std::time::Duration;

use paul_common::geometry::{beacon_orientation, euler_zyx_deg, quat_wxyz};
use paul_common::msg::{DatasetSample, SampleMeta, SampleSource, Spheres};
use rand::seq::index::sample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::physics::arm::BLADDERS_PER_SEGMENT;
use crate::physics::{Arm, ChannelMode};

/// What to generate.
#[derive(Debug, Clone, PartialEq)]
pub struct GeneratorConfig {
    /// Rig id written into every sample.
    pub rig: String,
    /// Dataset id written into every sample.
    pub dataset: String,
    /// Longest inflation time, ms (the paper's T_max).
    pub t_max_ms: f64,
    /// Number of samples; `None` for an endless stream.
    pub samples: Option<u64>,
    /// Bladders inflated per segment (the paper: 2 of 3).
    pub inflated_per_segment: usize,
    /// Standard deviation of the noise added to each sphere coordinate, mm.
    pub noise_mm: f64,
    /// Seed of the time vectors and the measurement noise.
    pub seed: u64,
    /// Simulate the swing after the last inflation and report how long it
    /// took to settle (slow); otherwise jump to the equilibrium, `settle_ms` 0.
    pub simulate_settling: bool,
    /// Open every inflation at once, each closed after its time, as the bench
    /// does with `safety.fill_together` (the bladders share the supply).
    pub fill_together: bool,
    /// Metadata: line pressure, bar.
    pub pressure_bar: f64,
    /// Metadata: ambient temperature, °C.
    pub temperature_c: f64,
}

impl Default for GeneratorConfig {
    fn default() -> Self {
        Self {
            rig: "sim".into(),
            dataset: "generated".into(),
            t_max_ms: 1000.0,
            samples: Some(1200),
            inflated_per_segment: 2,
            noise_mm: 0.3,
            seed: 0,
            simulate_settling: false,
            fill_together: false,
            pressure_bar: 1.2,
            temperature_c: 21.0,
        }
    }
}

/// Tip within this distance of its final position counts as settled, mm.
pub const SETTLED_MM: f64 = 0.5;

/// Yields generated dataset samples from an arm.
pub struct Generator {
    arm: Arm,
    cfg: GeneratorConfig,
    rng: ChaCha8Rng,
    index: u64,
}

impl Generator {
    /// A generator driving `arm` (its payload and parameters are the rig's).
    pub fn new(arm: Arm, cfg: GeneratorConfig) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Self {
            arm,
            cfg,
            rng,
            index: 0,
        }
    }

    /// The arm, e.g. to inject a fault between samples.
    pub fn arm_mut(&mut self) -> &mut Arm {
        &mut self.arm
    }

    /// Random inflation times under the paper's rules, ms, one per channel.
    pub fn draw_times(&mut self) -> Vec<f64> {
        let n = self.arm.channels();
        let per = self.cfg.inflated_per_segment.min(BLADDERS_PER_SEGMENT);
        let mut times = vec![0.0; n];
        for s in 0..n / BLADDERS_PER_SEGMENT {
            for b in sample(&mut self.rng, BLADDERS_PER_SEGMENT, per) {
                times[s * BLADDERS_PER_SEGMENT + b] = self.rng.gen_range(0.0..self.cfg.t_max_ms);
            }
        }
        times
    }

    /// Runs one time vector from zero and returns the settled sample; the arm
    /// is vented back to zero afterwards.
    pub fn measure(&mut self, times: &[f64]) -> DatasetSample {
        let quasi = !self.cfg.simulate_settling;
        self.arm.set_quasi_static(quasi);
        if self.cfg.fill_together {
            self.inflate_together(times);
        } else {
            for (c, &t) in times.iter().enumerate() {
                if t > 0.0 {
                    let _ = self.arm.set_valve(c, ChannelMode::Inflate);
                    self.arm.advance(Duration::from_secs_f64(t * 1e-3));
                    let _ = self.arm.set_valve(c, ChannelMode::Hold);
                }
            }
        }
        let settle_ms = if quasi { 0.0 } else { self.settle() };
        let sample = self.sample(times, self.arm.spheres(), settle_ms);
        self.vent();
        sample
    }

    /// Opens every inflation of `times` at once and closes each after its time.
    fn inflate_together(&mut self, times: &[f64]) {
        let mut order: Vec<usize> = (0..times.len()).filter(|&c| times[c] > 0.0).collect();
        order.sort_by(|&a, &b| times[a].total_cmp(&times[b]));
        for &c in &order {
            let _ = self.arm.set_valve(c, ChannelMode::Inflate);
        }
        let mut now = 0.0;
        for &c in &order {
            self.arm
                .advance(Duration::from_secs_f64((times[c] - now).max(0.0) * 1e-3));
            now = times[c];
            let _ = self.arm.set_valve(c, ChannelMode::Hold);
        }
    }

    /// Simulates until the tip stays within [`SETTLED_MM`] of its
    /// equilibrium; returns how long that took, ms.
    fn settle(&mut self) -> f64 {
        let mut fin = self.arm.clone();
        fin.relax();
        let target = fin.tip_mm();
        let (mut t, mut settled_at) = (0.0, 0.0);
        while t - settled_at < 1000.0 && t < 10_000.0 {
            self.arm.advance(Duration::from_millis(1));
            t += 1.0;
            let tip = self.arm.tip_mm();
            let d = (0..3).map(|i| (tip[i] - target[i]).powi(2)).sum::<f64>();
            if d.sqrt() > SETTLED_MM {
                settled_at = t;
            }
        }
        settled_at
    }

    fn vent(&mut self) {
        let n = self.arm.channels();
        let p = self.arm.params();
        let t = self.cfg.t_max_ms * p.deflation_factor * 1.2 + 10.0 * p.valve_flow_rise_ms;
        self.arm.set_quasi_static(true);
        let _ = self.arm.set_valves(&vec![ChannelMode::Exhaust; n]);
        self.arm.advance(Duration::from_secs_f64(t * 1e-3));
        let _ = self.arm.set_valves(&vec![ChannelMode::Hold; n]);
    }

    fn sample(&mut self, times: &[f64], truth: Spheres, settle_ms: f64) -> DatasetSample {
        let noise = Normal::new(0.0, self.cfg.noise_mm.max(0.0)).expect("finite noise");
        let mut jitter = |p: [f64; 3]| p.map(|x| x + noise.sample(&mut self.rng));
        let spheres = Spheres {
            green: jitter(truth.green),
            red: jitter(truth.red),
            blue: jitter(truth.blue),
        };
        let q = beacon_orientation(&spheres).expect("beacon spheres are never collinear");
        let index = self.index;
        self.index += 1;
        DatasetSample {
            rig: self.cfg.rig.clone(),
            dataset: self.cfg.dataset.clone(),
            index,
            stamp_ns: paul_common::now_ns(),
            t_max_ms: self.cfg.t_max_ms,
            times_pct: times
                .iter()
                .map(|t| 100.0 * t / self.cfg.t_max_ms)
                .collect(),
            position_mm: spheres.green,
            quaternion_wxyz: quat_wxyz(&q),
            euler_zyx_deg: euler_zyx_deg(&q),
            spheres_mm: spheres,
            reprojection_px: 0.0,
            settle_ms,
            meta: SampleMeta {
                pressure_bar: self.cfg.pressure_bar,
                temperature_c: self.cfg.temperature_c,
                payload_g: self.arm.params().payload_g,
            },
            source: SampleSource::Generated,
        }
    }
}

impl Iterator for Generator {
    type Item = DatasetSample;

    fn next(&mut self) -> Option<DatasetSample> {
        if self.cfg.samples.is_some_and(|n| self.index >= n) {
            return None;
        }
        let times = self.draw_times();
        Some(self.measure(&times))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::config::SimParams;

    fn generator(cfg: GeneratorConfig) -> Generator {
        Generator::new(Arm::new(&SimParams::default(), 3).unwrap(), cfg)
    }

    #[test]
    fn samples_follow_the_papers_rules() {
        let cfg = GeneratorConfig {
            samples: Some(20),
            ..GeneratorConfig::default()
        };
        let all: Vec<_> = generator(cfg).collect();
        assert_eq!(all.len(), 20);
        for (i, s) in all.iter().enumerate() {
            assert_eq!(s.index, i as u64);
            assert_eq!(s.source, SampleSource::Generated);
            assert_eq!(s.times_pct.len(), 9);
            for seg in s.times_pct.chunks(3) {
                assert!(seg.iter().filter(|&&t| t > 0.0).count() <= 2, "{seg:?}");
                assert!(seg.iter().all(|&t| (0.0..100.0).contains(&t)));
            }
            assert!(s.position_mm[2] < -250.0 && s.position_mm[2] > -400.0);
        }
    }

    #[test]
    fn returning_to_zero_makes_samples_repeatable() {
        let mut g = generator(GeneratorConfig {
            noise_mm: 0.0,
            ..GeneratorConfig::default()
        });
        let times = g.draw_times();
        let a = g.measure(&times);
        let _ = g.next();
        let b = g.measure(&times);
        let d = paul_common::geometry::distance_mm(a.position_mm, b.position_mm);
        // only the per-opening flow noise differs
        assert!(d < 5.0, "{d}");
        assert!(d > 0.0, "flow noise makes repeats differ");
    }

    #[test]
    fn bladders_filling_together_share_the_supply() {
        let times = [600.0, 400.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let bend = |fill_together| {
            let mut g = generator(GeneratorConfig {
                noise_mm: 0.0,
                fill_together,
                ..GeneratorConfig::default()
            });
            let p = g.measure(&times).position_mm;
            p[0].hypot(p[1])
        };
        let (alone, together) = (bend(false), bend(true));
        // Each bladder gets less air beside the other: the segment bends less.
        assert!(
            together < 0.95 * alone,
            "together {together} mm, alone {alone} mm"
        );
        assert!(
            together > 0.3 * alone,
            "together {together} mm, alone {alone} mm"
        );
    }

    #[test]
    fn simulated_settling_reports_a_settle_time() {
        let mut g = generator(GeneratorConfig {
            simulate_settling: true,
            ..GeneratorConfig::default()
        });
        let s = g.measure(&[600.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((500.0..3000.0).contains(&s.settle_ms), "{}", s.settle_ms);
    }
}
