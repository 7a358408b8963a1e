//! The closed-loop rule, plain and synchronous. Every step drives the arm
//! from zero (as the dataset's samples were measured) to the solver's times
//! for an aim point; the measured landing minus the aim is the model's
//! offset there. The next aim is the target less the mean offset measured so
//! far, so a model that is off by a smooth bias lands on the target, and the
//! arm's own scatter from one landing to the next averages out. Stops within
//! the tolerance, at the step limit, or when two steps running did no
//! better than the best one.

use paul_common::msg::{MoveEnd, Vec3};

/// The closed loop of one move.
#[derive(Debug, Clone)]
pub struct Corrector {
    target: Vec3,
    aim: Vec3,
    tol_mm: f64,
    max_corrections: usize,
    corrections: usize,
    offsets: Vec<Vec3>,
    best_error: f64,
    worse_in_a_row: usize,
}

/// What to do after a measured step.
#[derive(Debug, Clone, PartialEq)]
pub enum Next {
    /// Ask the solver for this position.
    Aim(Vec3),
    End(MoveEnd),
}

impl Corrector {
    pub fn new(target: Vec3, tol_mm: f64, max_corrections: usize) -> Self {
        Self {
            target,
            aim: target,
            tol_mm,
            max_corrections,
            corrections: 0,
            offsets: Vec::new(),
            best_error: f64::INFINITY,
            worse_in_a_row: 0,
        }
    }

    /// Feeds the position the last step reached (aimed at the last [`Next::Aim`]).
    pub fn after(&mut self, reached: Vec3) -> Next {
        let error = paul_common::geometry::distance_mm(reached, self.target);
        if error < self.best_error {
            self.best_error = error;
            self.worse_in_a_row = 0;
        } else {
            self.worse_in_a_row += 1;
        }
        if error <= self.tol_mm {
            return Next::End(MoveEnd::Tolerance);
        }
        if self.worse_in_a_row >= 2 {
            return Next::End(MoveEnd::NoImprovement);
        }
        if self.corrections >= self.max_corrections {
            return Next::End(MoveEnd::StepLimit);
        }
        self.offsets
            .push(std::array::from_fn(|i| reached[i] - self.aim[i]));
        let n = self.offsets.len() as f64;
        self.corrections += 1;
        self.aim = std::array::from_fn(|i| {
            self.target[i] - self.offsets.iter().map(|o| o[i]).sum::<f64>() / n
        });
        Next::Aim(self.aim)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_biased_model_is_corrected_in_one_step() {
        // The arm lands 3 mm off in x whatever it is asked: one shift fixes it.
        let mut c = Corrector::new([10.0, 0.0, -380.0], 1.0, 4);
        assert_eq!(c.after([13.0, 0.0, -380.0]), Next::Aim([7.0, 0.0, -380.0]));
        assert_eq!(c.after([10.2, 0.0, -380.0]), Next::End(MoveEnd::Tolerance));
    }

    #[test]
    fn offsets_are_averaged_over_the_steps() {
        let mut c = Corrector::new([0.0; 3], 0.1, 4);
        // Offsets +4 then (1 - (-4)) = +5: the next aim is -(4 + 5) / 2.
        assert_eq!(c.after([4.0, 0.0, 0.0]), Next::Aim([-4.0, 0.0, 0.0]));
        assert_eq!(c.after([1.0, 0.0, 0.0]), Next::Aim([-4.5, 0.0, 0.0]));
    }

    #[test]
    fn stops_after_two_steps_no_better_or_at_the_step_limit() {
        let mut c = Corrector::new([0.0; 3], 0.5, 4);
        assert!(matches!(c.after([2.0, 0.0, 0.0]), Next::Aim(_)));
        assert!(
            matches!(c.after([2.5, 0.0, 0.0]), Next::Aim(_)),
            "one worse step may be scatter"
        );
        assert_eq!(c.after([3.0, 0.0, 0.0]), Next::End(MoveEnd::NoImprovement));

        let mut c = Corrector::new([0.0; 3], 0.5, 2);
        assert!(matches!(c.after([8.0, 0.0, 0.0]), Next::Aim(_)));
        assert!(matches!(c.after([4.0, 0.0, 0.0]), Next::Aim(_)));
        assert_eq!(c.after([2.0, 0.0, 0.0]), Next::End(MoveEnd::StepLimit));
    }

    #[test]
    fn an_open_loop_landing_within_tolerance_needs_no_correction() {
        let mut c = Corrector::new([0.0; 3], 2.0, 4);
        assert_eq!(c.after([1.0, 1.0, 0.0]), Next::End(MoveEnd::Tolerance));
    }
}
