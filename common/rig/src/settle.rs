//! Deciding from the pose stream that the arm has settled, and the pose it
//! settled at: every valid pose of the last `window_ms` (rig time) lies
//! within `threshold_mm` of their mean, with at least `min_poses` of them;
//! no decision by `timeout_ms` is a failure. Never a fixed sleep. Plain and
//! synchronous: fed one observation at a time.

use std::collections::VecDeque;

use paul_common::geometry::{beacon_orientation, euler_zyx_deg, quat_wxyz};
use paul_common::msg::{EulerZyxDeg, QuatWxyz, SettleParams, Spheres, Vec3};

/// One pose of the stream.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obs {
    /// Rig time, ms (simulated time on a scaled rig).
    pub rig_ms: f64,
    /// Wall clock, ns since the Unix epoch (the pose's `stamp_ns`).
    pub stamp_ns: u64,
    pub valid: bool,
    pub spheres: Spheres,
    pub reprojection_px: f64,
}

/// The settled pose: the mean of the settled window's valid poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settled {
    pub position_mm: Vec3,
    pub quaternion_wxyz: QuatWxyz,
    pub euler_zyx_deg: EulerZyxDeg,
    pub spheres: Spheres,
    pub reprojection_px: f64,
    /// The mean stamp of the window's poses.
    pub stamp_ns: u64,
    /// Rig time from the first observation to the decision, ms.
    pub settle_ms: f64,
    pub poses: usize,
}

/// Why no settled pose came.
#[derive(Debug, Clone, PartialEq)]
pub enum Unsettled {
    /// No valid pose for [`NO_POSE_MS`] (`seen` poses, all invalid): the
    /// detection failed.
    NoValidPose { seen: usize },
    /// Valid poses, but still moving more than the threshold.
    StillMoving { spread_mm: f64 },
    /// The spheres of the mean pose give no orientation.
    Degenerate,
    /// No valid pose at all, again after what a person would try (the
    /// LEDs at full brightness, the next frames, the index measured once
    /// more from zero): the cameras do not see the beacon in this pose.
    Unseen { seen: usize },
}

impl std::fmt::Display for Unsettled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoValidPose { seen } => {
                write!(f, "no valid pose among {seen} (detection failed)")
            }
            Self::StillMoving { spread_mm } => {
                write!(f, "still moving {spread_mm:.2} mm at the timeout")
            }
            Self::Degenerate => write!(f, "the beacon spheres are collinear"),
            Self::Unseen { seen } => write!(
                f,
                "the cameras do not see the beacon: no valid pose among {seen}, with the LEDs at full brightness, in the next frames, nor measured again from zero"
            ),
        }
    }
}

/// Default rule, for camera poses and truth alike. The window spans a whole
/// swing of the arm (about 1.5 Hz): a shorter one can mistake the slow turn
/// of a swing for rest. Over a whole swing the mean cancels most of what
/// swing is left, so the threshold need only keep that small against the
/// rig's repeatability (flow noise alone moves the tip about 1.2 mm from one
/// repeat to the next) with the cameras' noise inside it: 1.5 mm. (A 0.5 mm
/// threshold for noise-free truth poses cost 0.5 s of rig time per sample
/// and measured no better repeatability.)
pub fn default_params() -> SettleParams {
    SettleParams {
        window_ms: 700.0,
        threshold_mm: 1.5,
        timeout_ms: 10_000.0,
        min_poses: 3,
    }
}

/// Rig time without a single valid pose (from the start, or since the last
/// one) after which the detection has failed, ms: the arm settles within a
/// swing (0.7 s) and every pose of it is measured, so two seconds of
/// invalid poses are a beacon not seen.
pub const NO_POSE_MS: f64 = 2000.0;

/// A settling decision in progress.
#[derive(Debug, Clone)]
pub struct Settler {
    params: SettleParams,
    start_ms: Option<f64>,
    window: VecDeque<Obs>,
    seen: usize,
    valid: usize,
    /// Rig time of the newest valid pose, ms, and the poses since it.
    last_valid_ms: Option<f64>,
    since_valid: usize,
    last_spread: f64,
}

fn mean3(points: impl Iterator<Item = Vec3>) -> Vec3 {
    let (mut sum, mut n) = ([0.0f64; 3], 0.0f64);
    for p in points {
        for i in 0..3 {
            sum[i] += p[i];
        }
        n += 1.0;
    }
    sum.map(|s| s / n.max(1.0))
}

fn dist(a: Vec3, b: Vec3) -> f64 {
    paul_common::geometry::distance_mm(a, b)
}

impl Settler {
    pub fn new(params: SettleParams) -> Self {
        Self {
            params,
            start_ms: None,
            window: VecDeque::new(),
            seen: 0,
            valid: 0,
            last_valid_ms: None,
            since_valid: 0,
            last_spread: f64::INFINITY,
        }
    }

    /// Feeds one pose: `Some(Ok)` once settled, `Some(Err)` at the timeout,
    /// `None` while undecided.
    pub fn push(&mut self, obs: Obs) -> Option<Result<Settled, Unsettled>> {
        let start = *self.start_ms.get_or_insert(obs.rig_ms);
        self.seen += 1;
        let now = obs.rig_ms;
        if obs.valid {
            self.valid += 1;
            self.last_valid_ms = Some(now);
            self.since_valid = 0;
            self.window.push_back(obs);
        } else {
            self.since_valid += 1;
        }
        while self
            .window
            .front()
            .is_some_and(|o| o.rig_ms < now - self.params.window_ms)
        {
            self.window.pop_front();
        }
        if now - start >= self.params.window_ms
            && self.window.len() >= self.params.min_poses.max(1) as usize
        {
            let centre = mean3(self.window.iter().map(|o| o.spheres.green));
            let spread = self
                .window
                .iter()
                .map(|o| dist(o.spheres.green, centre))
                .fold(0.0, f64::max);
            self.last_spread = spread;
            if spread <= self.params.threshold_mm {
                return Some(self.settled(now - start));
            }
        }
        // Not one valid pose in this long (from the start, or since the
        // last): the cameras do not see the beacon, and waiting out the
        // timeout would not change that.
        if now - self.last_valid_ms.unwrap_or(start) >= NO_POSE_MS {
            return Some(Err(Unsettled::NoValidPose {
                seen: self.since_valid,
            }));
        }
        if now - start >= self.params.timeout_ms {
            return Some(Err(if self.valid == 0 {
                Unsettled::NoValidPose { seen: self.seen }
            } else {
                Unsettled::StillMoving {
                    spread_mm: self.last_spread,
                }
            }));
        }
        None
    }

    /// What the decision would be now if no more poses came (the pose
    /// stream stopped): a failure.
    pub fn give_up(&self) -> Unsettled {
        if self.valid == 0 {
            Unsettled::NoValidPose { seen: self.seen }
        } else {
            Unsettled::StillMoving {
                spread_mm: self.last_spread,
            }
        }
    }

    fn settled(&self, settle_ms: f64) -> Result<Settled, Unsettled> {
        let w = &self.window;
        let spheres = Spheres {
            green: mean3(w.iter().map(|o| o.spheres.green)),
            red: mean3(w.iter().map(|o| o.spheres.red)),
            blue: mean3(w.iter().map(|o| o.spheres.blue)),
        };
        let q = beacon_orientation(&spheres).ok_or(Unsettled::Degenerate)?;
        let n = w.len();
        let stamp = w.iter().map(|o| o.stamp_ns as u128).sum::<u128>() / n as u128;
        Ok(Settled {
            position_mm: spheres.green,
            quaternion_wxyz: quat_wxyz(&q),
            euler_zyx_deg: euler_zyx_deg(&q),
            spheres,
            reprojection_px: w.iter().map(|o| o.reprojection_px).sum::<f64>() / n as f64,
            stamp_ns: stamp as u64,
            settle_ms,
            poses: n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(t: f64, x: f64, valid: bool) -> Obs {
        Obs {
            rig_ms: t,
            stamp_ns: (t * 1e6) as u64,
            valid,
            spheres: Spheres {
                green: [x, 0.0, -390.0],
                red: [x + 25.0, 0.0, -390.0],
                blue: [x, 25.0, -390.0],
            },
            reprojection_px: 0.5,
        }
    }

    fn run(
        s: &mut Settler,
        poses: impl Iterator<Item = Obs>,
    ) -> Option<Result<Settled, Unsettled>> {
        poses.into_iter().find_map(|o| s.push(o))
    }

    #[test]
    fn a_ringing_arm_settles_when_the_swing_dies_down() {
        let mut s = Settler::new(default_params());
        // Damped swing: 20 mm amplitude, decays with tau 400 ms, 1.5 Hz; a pose every 8 ms.
        let swing = (0..2000).map(|i| {
            let t = i as f64 * 8.0;
            let x = 100.0 + 20.0 * (-t / 400.0).exp() * (t * 1.5e-3 * std::f64::consts::TAU).cos();
            obs(t, x, true)
        });
        let settled = run(&mut s, swing).unwrap().unwrap();
        // |swing| < 1.5 mm once t > 400 ln(13.3) ≈ 1040 ms, judged over 700 ms.
        assert!(
            settled.settle_ms > 1000.0 && settled.settle_ms < 2000.0,
            "{settled:?}"
        );
        // The window's mean is much nearer the rest than the threshold.
        assert!((settled.position_mm[0] - 100.0).abs() < 0.3, "{settled:?}");
        assert!((settled.quaternion_wxyz[0] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn invalid_poses_are_left_out_of_the_mean() {
        let mut s = Settler::new(default_params());
        let poses = (0..100).map(|i| {
            let valid = i % 3 != 0;
            obs(i as f64 * 10.0, if valid { 50.0 } else { 900.0 }, valid)
        });
        let settled = run(&mut s, poses).unwrap().unwrap();
        assert!((settled.position_mm[0] - 50.0).abs() < 1e-9);
        assert!(settled.settle_ms >= 700.0 && settled.settle_ms < 720.0);
    }

    #[test]
    fn no_valid_pose_is_a_failed_detection_known_within_two_seconds() {
        // Not at the 10 s timeout: 2 s of rig time without a valid pose.
        let mut s = Settler::new(default_params());
        let poses = (0..2000).map(|i| obs(i as f64 * 10.0, 0.0, false));
        assert_eq!(
            run(&mut s, poses).unwrap().unwrap_err(),
            Unsettled::NoValidPose { seen: 201 }
        );
        // Lost for less than two seconds: the arm may still settle.
        let mut s = Settler::new(default_params());
        let poses = (0..2000).map(|i| obs(i as f64 * 10.0, 0.0, i == 150 || i > 300));
        assert!(run(&mut s, poses).unwrap().is_ok());
        // Seen, then lost for two seconds: known then, not at the timeout.
        let mut s = Settler::new(default_params());
        let poses = (0..2000).map(|i| obs(i as f64 * 10.0, 10.0 * i as f64, i < 50));
        assert_eq!(
            run(&mut s, poses).unwrap().unwrap_err(),
            Unsettled::NoValidPose { seen: 200 }
        );
    }

    #[test]
    fn an_arm_that_never_stops_times_out() {
        let mut s = Settler::new(default_params());
        let poses = (0..2000).map(|i| obs(i as f64 * 10.0, (i % 2) as f64 * 5.0, true));
        let err = run(&mut s, poses).unwrap().unwrap_err();
        assert!(matches!(err, Unsettled::StillMoving { spread_mm } if spread_mm > 2.0));
        assert!(err.to_string().contains("still moving"));
    }
}
