//! Where frames come from: a V4L2 camera or a video file through OpenCV's
//! `VideoCapture`, a folder of images, or the virtual camera of the
//! simulated rig. Each is a blocking [`Source`] run on its own thread by
//! [`capture_loop`], which reopens a failed source with back-off and never
//! gives up while the service runs.

mod sim;
mod video;

pub use sim::{SimSource, TruthSlot};
pub use video::{FolderSource, VideoSource};

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;

use crate::service::{Slot, Stats};

/// One frame's pixels: a rendered BGR frame or an OpenCV `Mat` (`CV_8UC3`).
pub enum Image {
    Bgr(paul_sim::render::Frame),
    Mat(Mat),
}

impl Image {
    /// Width and height, pixels.
    pub fn size(&self) -> (u32, u32) {
        match self {
            Image::Bgr(f) => (f.width, f.height),
            Image::Mat(m) => (m.cols().max(0) as u32, m.rows().max(0) as u32),
        }
    }
}

/// A captured frame.
pub struct Captured {
    /// Frame number from this source, counting every frame captured.
    pub seq: u64,
    /// Capture instant, ns since the Unix epoch (a simulated frame: its
    /// truth's stamp).
    pub stamp_ns: u64,
    /// The first frame after the source was (re)opened.
    pub fresh: bool,
    pub image: Image,
}

/// Why a source failed; the capture loop reopens it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum SourceError {
    #[error("cannot open {what}: {why}")]
    Open { what: String, why: String },
    #[error("{what} stopped delivering frames: {why}")]
    Lost { what: String, why: String },
}

/// A blocking frame source.
pub trait Source: Send {
    /// The next frame, blocking; `None` when `stop` was raised meanwhile.
    /// `recycled` is a used image the source may fill again.
    fn next(
        &mut self,
        stop: &AtomicBool,
        recycled: Option<Image>,
    ) -> Result<Option<Captured>, SourceError>;
}

/// Builds (opens) a source; called again after every failure.
pub type Opener = Box<dyn FnMut() -> Result<Box<dyn Source>, SourceError> + Send>;

/// First and longest wait between two attempts to reopen a source.
pub const BACKOFF_FIRST: Duration = Duration::from_millis(250);
pub const BACKOFF_MAX: Duration = Duration::from_secs(5);

/// The wait after `failures` failures in a row: doubling, capped.
pub fn backoff(failures: u32) -> Duration {
    let factor = 1u32 << failures.saturating_sub(1).min(8);
    (BACKOFF_FIRST * factor).min(BACKOFF_MAX)
}

/// Sleeps `d`, or less when `stop` is raised.
pub fn sleep_unless(stop: &AtomicBool, d: Duration) {
    let end = Instant::now() + d;
    while !stop.load(Ordering::Relaxed) {
        let now = Instant::now();
        if now >= end {
            return;
        }
        std::thread::sleep((end - now).min(Duration::from_millis(20)));
    }
}

/// Opens the source, hands its frames to `slot`, and on any failure logs it
/// once, reports it in `stats`, waits with back-off and reopens, until
/// `stop` is raised.
pub fn capture_loop(mut open: Opener, slot: Arc<Slot>, stats: Arc<Stats>, stop: Arc<AtomicBool>) {
    let mut failures = 0u32;
    let mut last_error: Option<String> = None;
    while !stop.load(Ordering::Relaxed) {
        let err = match open() {
            Err(e) => e,
            Ok(mut source) => {
                let mut fresh = true;
                loop {
                    match source.next(&stop, slot.recycled()) {
                        Ok(None) => return,
                        Ok(Some(mut frame)) => {
                            if fresh {
                                if failures > 0 {
                                    tracing::info!(
                                        "camera source back after {failures} failure(s)"
                                    );
                                }
                                failures = 0;
                                last_error = None;
                                stats.set_running();
                            }
                            frame.fresh = fresh;
                            fresh = false;
                            slot.put(frame, &stats);
                        }
                        Err(e) => break e,
                    }
                }
            }
        };
        failures += 1;
        let text = err.to_string();
        if last_error.as_deref() != Some(text.as_str()) {
            tracing::error!("{text}; retrying with back-off");
            last_error = Some(text.clone());
        }
        stats.set_retrying(text);
        sleep_unless(&stop, backoff(failures));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Polls `what` every 10 ms until it holds or `secs` pass.
    fn within(secs: u64, mut what: impl FnMut() -> bool) -> bool {
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            if what() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        what()
    }

    #[test]
    fn a_source_that_cannot_be_opened_or_goes_away_is_retried_until_it_is_back() {
        // A real folder source, its folder absent at first.
        let dir = std::env::temp_dir().join(format!("paul-camera-retry-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let open_dir = dir.clone();
        let open: Opener = Box::new(move || {
            FolderSource::open(&open_dir, 100.0).map(|s| Box::new(s) as Box<dyn Source>)
        });
        let (slot, stats) = (Arc::new(Slot::default()), Arc::new(Stats::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let worker = {
            let (slot, stats, stop) = (slot.clone(), stats.clone(), stop.clone());
            std::thread::spawn(move || capture_loop(open, slot, stats, stop))
        };
        let error_names_the_folder = || {
            let s = stats.snapshot();
            s.state == paul_common::msg::CameraState::Retrying
                && s.last_error.as_deref().is_some_and(|e| {
                    e.contains("cannot open image folder") && e.contains(&*dir.to_string_lossy())
                })
        };
        assert!(within(5, error_names_the_folder), "{:?}", stats.snapshot());
        assert!(slot.take(Duration::from_millis(50)).is_none());

        // The folder appears with an image: reopened, frames flow.
        std::fs::create_dir_all(&dir).unwrap();
        let image = Mat::new_rows_cols_with_default(
            24,
            32,
            opencv::core::CV_8UC3,
            opencv::core::Scalar::all(90.0),
        )
        .unwrap();
        let file = dir.join("a.png");
        opencv::imgcodecs::imwrite_def(&file.to_string_lossy(), &image).unwrap();
        assert!(
            within(10, || slot.take(Duration::from_millis(50)).is_some()),
            "{:?}",
            stats.snapshot()
        );
        // (Its one image shown, a folder plays again: reopened each time.)
        assert!(within(5, || stats.snapshot().reopens >= 1));

        // It goes away: retried again, the loop still alive.
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(within(10, error_names_the_folder), "{:?}", stats.snapshot());
        assert!(!worker.is_finished());
        stop.store(true, Ordering::Relaxed);
        assert!(within(10, || worker.is_finished()));
        worker.join().unwrap();
    }

    #[test]
    fn backoff_doubles_up_to_a_cap() {
        assert_eq!(backoff(1), BACKOFF_FIRST);
        assert_eq!(backoff(2), BACKOFF_FIRST * 2);
        assert_eq!(backoff(3), BACKOFF_FIRST * 4);
        assert_eq!(backoff(30), BACKOFF_MAX);
    }
}
