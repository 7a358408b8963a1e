//! The capture thread: opens a camera's [`Source`], hands its frames to
//! the [`Slot`] the processor takes them from, and on any failure reports
//! it in the [`Stats`] and reopens the source with back-off, until stopped.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use super::{Slot, Stats};
use crate::source::{backoff, sleep_unless, Opener};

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
    use std::time::{Duration, Instant};

    use opencv::core::Mat;

    use crate::source::{FolderSource, Source};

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
}
