//! The closed-loop rule, plain and synchronous. Every step drives the arm
//! from zero (as the dataset's samples were measured). Near the times of
//! the last step the forward model is off by a bias that changes slowly, so
//! the rule estimates that bias (the measured tip less the model's, averaged
//! over the steps, which also averages the arm's own scatter from one
//! landing to the next) and moves the times along the model's local
//! Jacobian until model plus bias reaches the target: small changes of the
//! same bladders, never a jump to another solution of the redundant arm.
//! It stops within the tolerance, at the step limit, or when three steps
//! running did no better than the best one (a landing scatters by the rig's
//! repeatability, about 1.4 mm, so one or two worse landings are often luck); a loop that ends worse than its
//! best step goes back to that step's times ([`Corrector::back_to_best`]),
//! so a closed-loop move never ends on its worst pose.

use nalgebra::{DMatrix, DVector, UnitQuaternion};
use paul_common::msg::{MoveEnd, Vec3};

/// Steps running no better than the best one that end the loop.
pub const WORSE_IN_A_ROW: usize = 3;

/// How much worse than its best step a loop may end before it goes back to
/// that step's times, mm: below this, the difference is the cameras' noise.
pub const BACK_TO_BEST_MM: f64 = 0.1;

/// The model's view of the times of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Local {
    pub times_ms: Vec<f64>,
    /// The forward model's tip for these times.
    pub model_mm: Vec3,
    /// d tip / d time for each channel in `channels`, mm per ms.
    pub jacobian: Vec<Vec3>,
    /// The model's orientation for these times.
    pub model_rotation: UnitQuaternion<f64>,
    /// Its rotation per ms of each channel in `channels` (a rotation
    /// vector in the rig frame), degrees per ms.
    pub rotation_jacobian: Vec<Vec3>,
    /// The channels the step may change (the inflated ones: the others stay
    /// at zero, so the rule never inflates a third bladder of a segment).
    pub channels: Vec<usize>,
}

/// The closed loop of one move.
#[derive(Debug, Clone)]
pub struct Corrector {
    target: Vec3,
    /// An orientation to hold, and the mm one degree of it counts as.
    orientation: Option<(UnitQuaternion<f64>, f64)>,
    tol_mm: f64,
    max_corrections: usize,
    corrections: usize,
    biases: Vec<Vec3>,
    best_error: f64,
    /// The step (from 0) that came nearest the target, and the last step's error.
    best_step: usize,
    steps: usize,
    last_error: f64,
    open_error: f64,
    worse_in_a_row: usize,
}

/// What to do after a measured step.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Drive these times next.
    Times(Vec<f64>),
    End(MoveEnd),
}

/// Relative damping of the least-squares step (keeps a badly conditioned
/// Jacobian from asking for huge times).
const DAMPING: f64 = 1e-3;

impl Corrector {
    pub fn new(target: Vec3, tol_mm: f64, max_corrections: usize) -> Self {
        Self {
            target,
            orientation: None,
            tol_mm,
            max_corrections,
            corrections: 0,
            biases: Vec::new(),
            best_error: f64::INFINITY,
            best_step: 0,
            steps: 0,
            last_error: f64::INFINITY,
            open_error: f64::INFINITY,
            worse_in_a_row: 0,
        }
    }

    /// Holds `orientation` too (the model's, as the solver does), one degree
    /// of error counting as `mm_per_deg` mm.
    pub fn holding(mut self, orientation: UnitQuaternion<f64>, mm_per_deg: f64) -> Self {
        self.orientation = Some((orientation, mm_per_deg));
        self
    }

    /// Whether the loop goes on after a step that reached `reached`.
    pub fn decide(&mut self, reached: Vec3) -> Option<MoveEnd> {
        let error = self.record(reached);
        if error <= self.tol_mm {
            return Some(MoveEnd::Tolerance);
        }
        if self.worse_in_a_row >= WORSE_IN_A_ROW {
            return Some(MoveEnd::NoImprovement);
        }
        if self.corrections >= self.max_corrections {
            return Some(MoveEnd::StepLimit);
        }
        None
    }

    /// Counts a step that reached `reached` (a step back to the best one
    /// too): its error, mm.
    pub fn record(&mut self, reached: Vec3) -> f64 {
        let error = paul_common::geometry::distance_mm(reached, self.target);
        self.steps += 1;
        self.last_error = error;
        if self.steps == 1 {
            self.open_error = error;
        }
        if error < self.best_error {
            self.best_error = error;
            self.best_step = self.steps - 1;
            self.worse_in_a_row = 0;
        } else {
            self.worse_in_a_row += 1;
        }
        error
    }

    /// The step to go back to when the loop ended more than
    /// [`BACK_TO_BEST_MM`] worse than its best one, or worse at all than
    /// its open-loop step.
    pub fn back_to_best(&self) -> Option<usize> {
        let worse = self.last_error > self.best_error + BACK_TO_BEST_MM
            || self.last_error > self.open_error;
        (self.steps > 1 && worse && self.best_step != self.steps - 1).then_some(self.best_step)
    }

    /// Where the model plus the bias so far expects `local`'s times to land.
    pub fn expected(&self, local: &Local) -> Vec3 {
        let n = self.biases.len().max(1) as f64;
        std::array::from_fn(|i| {
            local.model_mm[i] + self.biases.iter().map(|b| b[i]).sum::<f64>() / n
        })
    }

    /// The next times, from the step that reached `reached` at `local`;
    /// each time kept within `0..=t_max_ms`.
    /// `reached` is `None` for a step whose landing says nothing of the
    /// model's bias from zero (a move from the current state, where the
    /// transition and the silicone's play decide where it lands).
    pub fn next_times(&mut self, reached: Option<Vec3>, local: &Local, t_max_ms: f64) -> Vec<f64> {
        if let Some(reached) = reached {
            self.biases
                .push(std::array::from_fn(|i| reached[i] - local.model_mm[i]));
        }
        let n = self.biases.len().max(1) as f64;
        let bias: Vec3 = std::array::from_fn(|i| self.biases.iter().map(|b| b[i]).sum::<f64>() / n);
        // Where the model must go so that model + bias is the target (and,
        // held, the model's orientation the target's).
        let mut rows: Vec<f64> = (0..3)
            .map(|i| self.target[i] - bias[i] - local.model_mm[i])
            .collect();
        if let Some((q, w)) = self.orientation {
            // The turn from the model's orientation to the target's, weighted.
            let turn = (q * local.model_rotation.inverse()).scaled_axis();
            rows.extend(turn.iter().map(|r| r.to_degrees() * w));
        }
        let w = self.orientation.map_or(0.0, |o| o.1);
        let k = local.channels.len();
        let want = DVector::from_vec(rows);
        let j = DMatrix::from_fn(want.len(), k, |r, c| {
            if r < 3 {
                local.jacobian[c][r]
            } else {
                local.rotation_jacobian[c][r - 3] * w
            }
        });
        let jtj = j.transpose() * &j;
        let lambda = DAMPING * jtj.trace().max(1e-12) / k.max(1) as f64;
        let step = (jtj + DMatrix::identity(k, k) * lambda)
            .lu()
            .solve(&(j.transpose() * want))
            .unwrap_or_else(|| DVector::zeros(k));
        self.corrections += 1;
        let mut times = local.times_ms.clone();
        for (i, &c) in local.channels.iter().enumerate() {
            times[c] = (times[c] + step[i]).clamp(0.0, t_max_ms);
        }
        times
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear arm: tip = A t, and a model of it off by `bias`.
    fn local(times: &[f64], model_bias: Vec3) -> (Local, Vec3) {
        let a = [[0.05, 0.0, 0.02], [0.0, 0.04, -0.01], [0.01, 0.01, 0.03]];
        let tip = |t: &[f64]| -> Vec3 {
            std::array::from_fn(|r| (0..3).map(|c| a[r][c] * t[c]).sum::<f64>())
        };
        let real = tip(times);
        let l = Local {
            times_ms: times.to_vec(),
            model_mm: std::array::from_fn(|i| real[i] - model_bias[i]),
            jacobian: (0..3).map(|c| std::array::from_fn(|r| a[r][c])).collect(),
            model_rotation: UnitQuaternion::identity(),
            rotation_jacobian: vec![[0.0; 3]; 3],
            channels: vec![0, 1, 2],
        };
        (l, real)
    }

    #[test]
    fn a_biased_model_is_corrected_in_one_step() {
        let target = [12.0, 9.0, 11.0];
        let mut c = Corrector::new(target, 0.01, 4);
        let (l, reached) = local(&[200.0, 200.0, 200.0], [2.0, -1.0, 0.5]);
        assert_eq!(c.decide(reached), None);
        let next = c.next_times(Some(reached), &l, 1000.0);
        let (_, reached) = local(&next, [2.0, -1.0, 0.5]);
        let err = paul_common::geometry::distance_mm(reached, target);
        assert!(err < 0.05, "{err} mm after one step: {next:?}");
        assert_eq!(c.decide(reached), Some(MoveEnd::Tolerance));
    }

    #[test]
    fn only_the_inflated_channels_move_and_times_stay_in_range() {
        let mut c = Corrector::new([100.0, 100.0, 100.0], 0.1, 4);
        let (mut l, reached) = local(&[300.0, 0.0, 900.0], [0.0; 3]);
        l.channels = vec![0, 2];
        l.jacobian = vec![l.jacobian[0], l.jacobian[2]];
        l.rotation_jacobian = vec![[0.0; 3]; 2];
        let next = c.next_times(Some(reached), &l, 1000.0);
        assert_eq!(next[1], 0.0, "a channel at zero stays there");
        assert!(
            next.iter().all(|&t| (0.0..=1000.0).contains(&t)),
            "{next:?}"
        );
    }

    #[test]
    fn a_held_orientation_is_corrected_with_the_position() {
        // Channel 2 only turns the tip (about x), the others only move it.
        let target = [12.0, 9.0, 0.0];
        let want = UnitQuaternion::from_scaled_axis(nalgebra::Vector3::x() * 0.1);
        let mut c = Corrector::new(target, 0.01, 4).holding(want, 1.0);
        let l = Local {
            times_ms: vec![100.0, 100.0, 100.0],
            model_mm: [5.0, 4.0, 0.0],
            jacobian: vec![[0.05, 0.0, 0.0], [0.0, 0.05, 0.0], [0.0; 3]],
            model_rotation: UnitQuaternion::identity(),
            rotation_jacobian: vec![[0.0; 3], [0.0; 3], [0.02, 0.0, 0.0]],
            channels: vec![0, 1, 2],
        };
        let t = c.next_times(Some(l.model_mm), &l, 1000.0);
        assert!(
            (t[0] - 240.0).abs() < 1.0 && (t[1] - 200.0).abs() < 1.0,
            "{t:?}"
        );
        // 0.1 rad = 5.73 degrees at 0.02 degrees per ms: 286 ms more.
        assert!((t[2] - 386.5).abs() < 2.0, "{t:?}");
    }

    #[test]
    fn biases_are_averaged_over_the_steps() {
        let mut c = Corrector::new([0.0; 3], 0.1, 4);
        let (l, _) = local(&[100.0; 3], [0.0; 3]);
        // Two landings 1 mm either side of the model: the mean bias is zero,
        // so the step aims the model itself at the target.
        let model = l.model_mm;
        let _ = c.next_times(Some([model[0] + 1.0, model[1], model[2]]), &l, 1000.0);
        let t = c.next_times(Some([model[0] - 1.0, model[1], model[2]]), &l, 1000.0);
        let (_, real) = local(&t, [0.0; 3]);
        assert!(
            paul_common::geometry::distance_mm(real, [0.0; 3]) < 0.05,
            "{real:?}"
        );
    }

    #[test]
    fn stops_after_three_steps_no_better_or_at_the_step_limit() {
        let mut c = Corrector::new([0.0; 3], 0.5, 4);
        assert_eq!(c.decide([2.0, 0.0, 0.0]), None);
        assert_eq!(
            c.decide([2.5, 0.0, 0.0]),
            None,
            "one worse step may be scatter"
        );
        assert_eq!(c.decide([3.0, 0.0, 0.0]), None, "two may be too");
        assert_eq!(c.decide([2.2, 0.0, 0.0]), Some(MoveEnd::NoImprovement));

        let mut c = Corrector::new([0.0; 3], 0.5, 1);
        let (l, _) = local(&[100.0; 3], [0.0; 3]);
        assert_eq!(c.decide([8.0, 0.0, 0.0]), None);
        let _ = c.next_times(Some([8.0, 0.0, 0.0]), &l, 1000.0);
        assert_eq!(c.decide([4.0, 0.0, 0.0]), Some(MoveEnd::StepLimit));
    }

    #[test]
    fn a_loop_that_ends_worse_than_its_best_step_goes_back_to_it() {
        // The reported case: 1.40 mm open loop, then 1.63 and 2.19 mm.
        let mut c = Corrector::new([0.0; 3], 1.0, 4);
        assert_eq!(c.decide([1.40, 0.0, 0.0]), None);
        assert_eq!(c.back_to_best(), None, "one step: nothing to go back to");
        assert_eq!(c.decide([1.63, 0.0, 0.0]), None);
        assert_eq!(c.decide([2.19, 0.0, 0.0]), None);
        assert_eq!(c.decide([1.71, 0.0, 0.0]), Some(MoveEnd::NoImprovement));
        assert_eq!(c.back_to_best(), Some(0));

        let mut c = Corrector::new([0.0; 3], 0.5, 4);
        c.decide([3.0, 0.0, 0.0]);
        c.decide([1.2, 0.0, 0.0]);
        c.decide([1.25, 0.0, 0.0]);
        assert_eq!(c.back_to_best(), None, "within the noise of the best");
        c.decide([1.9, 0.0, 0.0]);
        assert_eq!(c.back_to_best(), Some(1));

        // Worse than the open loop at all, even within the noise of the best.
        let mut c = Corrector::new([0.0; 3], 0.5, 4);
        c.decide([1.62, 0.0, 0.0]);
        c.decide([1.65, 0.0, 0.0]);
        assert_eq!(c.back_to_best(), Some(0));
        c.record([1.60, 0.0, 0.0]);
        assert_eq!(c.back_to_best(), None, "the last step is the best");
    }

    #[test]
    fn an_open_loop_landing_within_tolerance_needs_no_correction() {
        let mut c = Corrector::new([0.0; 3], 2.0, 4);
        assert_eq!(c.decide([1.0, 1.0, 0.0]), Some(MoveEnd::Tolerance));
    }
}
