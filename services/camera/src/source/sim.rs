//! The simulated rig's camera: at the configured frame rate it takes a
//! `<ns>/sim/truth`, builds the scene (spheres, the arm body from the
//! segments' bends, LEDs, this camera's occlusions) and renders it with the
//! virtual camera; while the calibration board is shown, the board alone.
//! The frame carries the truth's `stamp_ns`.
//!
//! The simulated cameras are triggered together, as a lab triggers its
//! stereo cameras from one line: each exposes on the ticks of one shared
//! grid (multiples of the frame period on the wall clock) the newest truth
//! stamped at or before the tick, so cameras at one rate render the same
//! truth and their frames pair exactly in the triangulator.

use std::collections::VecDeque;
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use paul_common::backbone::truth_centre_line;
use paul_common::config::SimParams;
use paul_common::msg::SimTruth;
use paul_twin::physics::dynamics::Body;
use paul_twin::render::{occluded_for, BoardPose, CameraRenderer, Checkerboard, Frame, Scene};

use super::{sleep_unless, Captured, Image, Source, SourceError};

/// No truth for this long: the simulator is gone (the source fails and is
/// reopened with back-off).
pub const TRUTH_SILENCE: Duration = Duration::from_secs(1);

/// How long after a tick the camera exposes: the truth published just
/// before the tick has reached every camera by then, even on a loaded
/// machine (cameras that choose from different sets of truths would render
/// different instants).
pub const TRUTH_DELIVERY: Duration = Duration::from_millis(5);
/// Truths kept to choose from (0.3 s at the simulator's 100 Hz).
const KEPT: usize = 32;

/// The recent truths and when the newest arrived, filled by the zenoh
/// subscriber.
#[derive(Default)]
pub struct TruthSlot(Mutex<(VecDeque<SimTruth>, Option<Instant>)>);

impl TruthSlot {
    pub fn put(&self, truth: SimTruth) {
        let mut kept = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if kept.0.len() == KEPT {
            kept.0.pop_front();
        }
        kept.0.push_back(truth);
        kept.1 = Some(Instant::now());
    }

    /// When the newest truth arrived.
    fn arrived(&self) -> Option<Instant> {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).1
    }

    /// The newest truth stamped at or before `tick_ns` (the oldest kept
    /// when all are newer).
    fn at(&self, tick_ns: u64) -> Option<SimTruth> {
        let kept = self.0.lock().unwrap_or_else(|e| e.into_inner());
        kept.0
            .iter()
            .rev()
            .find(|t| t.stamp_ns <= tick_ns)
            .or(kept.0.front())
            .cloned()
    }
}

/// The next tick of the shared grid of period `period_ns` whose exposure
/// (tick + [`TRUTH_DELIVERY`]) is after `now_ns`.
fn next_tick(now_ns: u64, period_ns: u64) -> u64 {
    let delivery = TRUTH_DELIVERY.as_nanos() as u64;
    (now_ns.saturating_sub(delivery) / period_ns + 1) * period_ns
}

/// Renders the truth through one virtual camera.
pub struct SimSource {
    cam: String,
    renderer: Arc<CameraRenderer>,
    body: Body,
    truth: Arc<TruthSlot>,
    period_ns: u64,
    opened: Instant,
    last_stamp: Option<u64>,
    seq: u64,
}

impl SimSource {
    pub fn new(
        cam: &str,
        renderer: Arc<CameraRenderer>,
        params: &SimParams,
        truth: Arc<TruthSlot>,
        fps: f64,
    ) -> SimSource {
        SimSource {
            cam: cam.to_string(),
            renderer,
            body: Body::new(params),
            truth,
            period_ns: (1e9 / fps.max(0.1)) as u64,
            opened: Instant::now(),
            last_stamp: None,
            seq: 0,
        }
    }
}

impl Source for SimSource {
    fn next(
        &mut self,
        stop: &AtomicBool,
        recycled: Option<Image>,
    ) -> Result<Option<Captured>, SourceError> {
        let mut frame = match recycled {
            Some(Image::Bgr(f)) => f,
            _ => Frame::new(0, 0),
        };
        loop {
            let now = paul_common::now_ns();
            let tick = next_tick(now, self.period_ns);
            let expose = tick + TRUTH_DELIVERY.as_nanos() as u64;
            sleep_unless(stop, Duration::from_nanos(expose.saturating_sub(now)));
            if stop.load(std::sync::atomic::Ordering::Relaxed) {
                return Ok(None);
            }
            let since = self.truth.arrived().unwrap_or(self.opened);
            if since.elapsed() > TRUTH_SILENCE {
                return Err(SourceError::Lost {
                    what: format!("simulated camera {}", self.cam),
                    why: format!(
                        "no simulator truth for {:.1} s (is paul-sim running?)",
                        since.elapsed().as_secs_f64()
                    ),
                });
            }
            // A truth for this tick that is late on this machine is waited
            // for (up to half a period): skipping the tick would leave the
            // other cameras' frames of it without a partner.
            let late = tick + self.period_ns / 2;
            let truth = loop {
                let truth = self.truth.at(tick);
                let fresh = truth
                    .as_ref()
                    .is_some_and(|t| self.last_stamp != Some(t.stamp_ns));
                if fresh
                    || paul_common::now_ns() >= late
                    || stop.load(std::sync::atomic::Ordering::Relaxed)
                {
                    break truth;
                }
                std::thread::sleep(Duration::from_millis(1));
            };
            let Some(truth) = truth else { continue };
            if self.last_stamp == Some(truth.stamp_ns) {
                continue; // the simulator has not moved on: no new frame
            }
            self.last_stamp = Some(truth.stamp_ns);
            self.seq += 1;
            render(
                &self.renderer,
                &self.body,
                &self.cam,
                &truth,
                self.seq,
                &mut frame,
            )
            .map_err(|e| SourceError::Lost {
                what: format!("simulated camera {}", self.cam),
                why: e.to_string(),
            })?;
            // The board is still and slow to render (supersampled): its
            // frame is stamped when it is done, so it is not dropped as late.
            let stamp_ns = match truth.board {
                Some(_) => paul_common::now_ns(),
                None => truth.stamp_ns,
            };
            return Ok(Some(Captured {
                seq: self.seq,
                stamp_ns,
                fresh: false,
                image: Image::Bgr(frame),
            }));
        }
    }
}

/// Renders `truth` as camera `cam` sees it, frame `seq`'s noise.
pub fn render(
    renderer: &CameraRenderer,
    body: &Body,
    cam: &str,
    truth: &SimTruth,
    seq: u64,
    out: &mut Frame,
) -> Result<(), paul_twin::render::RenderError> {
    if let Some(board) = truth.board {
        // The calibration board in front of the camera: it alone is seen.
        let board_pose: BoardPose = board.into();
        return renderer
            .render_checkerboard(&Checkerboard::default(), &board_pose, seq, out)
            .map(|_| ());
    }
    let backbone = truth_centre_line(body.connector_mm, &truth.segments, 6);
    let occluded = occluded_for(cam, &truth.occluded);
    let mut scene = Scene::new(truth.spheres_mm, truth.led_rgb, &backbone);
    scene.occluded = &occluded;
    renderer.render_into(&scene, seq, out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_twin::physics::Arm;

    #[test]
    fn cameras_on_one_grid_pick_the_same_truth() {
        let period = 33_333_333;
        // Two cameras waking a few ms apart aim at the same tick.
        let (a, b) = (
            next_tick(1_000_012_000_000, period),
            next_tick(1_000_019_000_000, period),
        );
        assert_eq!(a, b);
        assert_eq!(a % period, 0);
        assert!(a + TRUTH_DELIVERY.as_nanos() as u64 > 1_000_019_000_000);
        // Of the truths kept, the newest at or before the tick.
        let slot = TruthSlot::default();
        let arm = Arm::new(&SimParams::default(), 3).unwrap();
        for stamp in [a - 25_000_000, a - 15_000_000, a - 5_000_000, a + 5_000_000] {
            slot.put(arm.truth(stamp));
        }
        assert_eq!(slot.at(a).unwrap().stamp_ns, a - 5_000_000);
        assert_eq!(slot.at(a - 30_000_000).unwrap().stamp_ns, a - 25_000_000);
    }
}
