//! Where frames come from: a V4L2 camera or a video file through OpenCV's
//! `VideoCapture`, a folder of images, or the virtual camera of the
//! simulated rig. Each is a blocking [`Source`], run on its own thread by the
//! service's capture loop, which reopens a failed one after [`backoff`].

mod sim;
mod video;

pub use sim::{SimSource, TruthSlot};
pub use video::{FolderSource, VideoSource};

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;

/// One frame's pixels: a rendered BGR frame or an OpenCV `Mat` (`CV_8UC3`).
pub enum Image {
    Bgr(paul_twin::render::Frame),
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backoff_doubles_up_to_a_cap() {
        assert_eq!(backoff(1), BACKOFF_FIRST);
        assert_eq!(backoff(2), BACKOFF_FIRST * 2);
        assert_eq!(backoff(3), BACKOFF_FIRST * 4);
        assert_eq!(backoff(30), BACKOFF_MAX);
    }
}
