//! The hand-over between the capture thread and the detector thread: one
//! frame deep. A new frame replaces one not yet taken (the old one counts as
//! dropped), so the detector always gets the newest frame and never falls
//! behind. Used images travel back to the capture thread for reuse.

use std::sync::{Condvar, Mutex};
use std::time::Duration;

use crate::source::{Captured, Image};

use super::Stats;

/// A one-frame mailbox plus a small pool of used images.
#[derive(Default)]
pub struct Slot {
    frame: Mutex<Option<Captured>>,
    ready: Condvar,
    pool: Mutex<Vec<Image>>,
}

impl Slot {
    /// Hands over `frame`; a frame still waiting is dropped (and counted).
    pub fn put(&self, frame: Captured, stats: &Stats) {
        let old = self
            .frame
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .replace(frame);
        if let Some(old) = old {
            stats.count_drop();
            self.recycle(old.image);
        }
        self.ready.notify_one();
    }

    /// The waiting frame, waiting up to `timeout` for one.
    pub fn take(&self, timeout: Duration) -> Option<Captured> {
        let guard = self.frame.lock().unwrap_or_else(|e| e.into_inner());
        let (mut guard, _) = self
            .ready
            .wait_timeout_while(guard, timeout, |f| f.is_none())
            .unwrap_or_else(|e| e.into_inner());
        guard.take()
    }

    /// Gives a used image back for the capture thread to fill again.
    pub fn recycle(&self, image: Image) {
        let mut pool = self.pool.lock().unwrap_or_else(|e| e.into_inner());
        if pool.len() < 2 {
            pool.push(image);
        }
    }

    /// A used image, if there is one.
    pub fn recycled(&self) -> Option<Image> {
        self.pool.lock().unwrap_or_else(|e| e.into_inner()).pop()
    }

    /// Wakes a waiting [`Slot::take`] (at shutdown).
    pub fn wake(&self) {
        self.ready.notify_all();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_twin::render::Frame;

    fn frame(seq: u64) -> Captured {
        Captured {
            seq,
            stamp_ns: seq,
            fresh: false,
            image: Image::Bgr(Frame::new(2, 2)),
        }
    }

    #[test]
    fn the_newest_frame_wins_and_the_replaced_one_is_counted() {
        let slot = Slot::default();
        let stats = Stats::default();
        slot.put(frame(1), &stats);
        slot.put(frame(2), &stats);
        assert_eq!(slot.take(Duration::ZERO).map(|f| f.seq), Some(2));
        assert_eq!(stats.dropped(), 1);
        assert!(slot.take(Duration::from_millis(5)).is_none());
        assert!(slot.recycled().is_some(), "the replaced image is reused");
    }
}
