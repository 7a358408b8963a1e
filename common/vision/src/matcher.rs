//! Matching the cameras' frames by capture stamp.
//!
//! Every camera delivers its frames in stamp order. Frames whose stamps lie
//! within `tolerance_ns` of each other (half a frame period for real cameras;
//! the simulated cameras stamp a frame with its truth's stamp, so theirs are
//! equal) form one frame set. A set is complete when every camera has added
//! a frame; it is given up on (and handed out with the missing cameras
//! marked) once every missing camera has delivered a later frame, or once a
//! frame more than `max_wait_ns` newer has arrived from any camera (a camera
//! gone quiet). Time here is the stamps' own, never the wall clock, so the
//! matching is deterministic.

use std::collections::VecDeque;

use paul_common::msg::CameraBlobs;

/// One instant's frames, one slot per camera (in the matcher's camera order).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameSet {
    /// The stamp of the set's first frame, ns.
    pub stamp_ns: u64,
    /// `(camera, its frame or None)` for every camera.
    pub frames: Vec<(String, Option<CameraBlobs>)>,
}

impl FrameSet {
    /// The frame of camera `cam`, when it has one in this set.
    pub fn frame(&self, cam: &str) -> Option<&CameraBlobs> {
        self.frames
            .iter()
            .find(|(n, _)| n == cam)
            .and_then(|(_, f)| f.as_ref())
    }

    /// The cameras without a frame in this set.
    pub fn missing(&self) -> impl Iterator<Item = &str> {
        self.frames
            .iter()
            .filter(|(_, f)| f.is_none())
            .map(|(c, _)| c.as_str())
    }
}

/// Counters of frames the matcher could not use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MatchStats {
    /// Frames from a camera the matcher does not know.
    pub unknown_camera: u64,
    /// Frames older than a set already handed out.
    pub late: u64,
    /// A second frame of one camera for the same set (the older one is kept).
    pub duplicate: u64,
}

#[derive(Debug)]
struct Pending {
    stamp_ns: u64,
    frames: Vec<Option<CameraBlobs>>,
}

/// Groups frames of several cameras into [`FrameSet`]s.
#[derive(Debug)]
pub struct Matcher {
    cameras: Vec<String>,
    tolerance_ns: u64,
    max_wait_ns: u64,
    pending: VecDeque<Pending>,
    /// Newest stamp delivered by each camera.
    last: Vec<Option<u64>>,
    newest_ns: u64,
    /// Stamp of the last set handed out.
    emitted_ns: Option<u64>,
    stats: MatchStats,
}

impl Matcher {
    /// A matcher for `cameras` (names as in the blobs' `cam`).
    pub fn new(cameras: Vec<String>, tolerance_ns: u64, max_wait_ns: u64) -> Matcher {
        let n = cameras.len();
        Matcher {
            cameras,
            tolerance_ns,
            max_wait_ns: max_wait_ns.max(tolerance_ns),
            pending: VecDeque::new(),
            last: vec![None; n],
            newest_ns: 0,
            emitted_ns: None,
            stats: MatchStats::default(),
        }
    }

    /// Frames it could not use so far.
    pub fn stats(&self) -> MatchStats {
        self.stats
    }

    /// The cameras, in slot order.
    pub fn cameras(&self) -> &[String] {
        &self.cameras
    }

    /// Adds one frame; returns the sets that are now complete or given up
    /// on, oldest first.
    pub fn push(&mut self, frame: CameraBlobs) -> Vec<FrameSet> {
        let Some(c) = self.cameras.iter().position(|n| *n == frame.cam) else {
            self.stats.unknown_camera += 1;
            return Vec::new();
        };
        let stamp = frame.stamp_ns;
        if self
            .emitted_ns
            .is_some_and(|e| stamp.saturating_add(self.tolerance_ns) <= e)
        {
            self.stats.late += 1;
            return Vec::new();
        }
        self.last[c] = Some(self.last[c].map_or(stamp, |l| l.max(stamp)));
        self.newest_ns = self.newest_ns.max(stamp);
        let tol = self.tolerance_ns;
        // The closest pending set within tolerance.
        let near = self
            .pending
            .iter()
            .enumerate()
            .filter(|(_, p)| p.stamp_ns.abs_diff(stamp) <= tol)
            .min_by_key(|(_, p)| p.stamp_ns.abs_diff(stamp))
            .map(|(i, _)| i);
        match near {
            Some(i) if self.pending[i].frames[c].is_some() => self.stats.duplicate += 1,
            Some(i) => self.pending[i].frames[c] = Some(frame),
            None => {
                let mut frames = vec![None; self.cameras.len()];
                frames[c] = Some(frame);
                let at = self.pending.partition_point(|p| p.stamp_ns < stamp);
                self.pending.insert(
                    at,
                    Pending {
                        stamp_ns: stamp,
                        frames,
                    },
                );
            }
        }
        self.drain()
    }

    /// Hands out the sets at the front that can no longer change.
    fn drain(&mut self) -> Vec<FrameSet> {
        let mut out = Vec::new();
        while let Some(front) = self.pending.front() {
            if !self.settled(front) {
                break;
            }
            let Some(p) = self.pending.pop_front() else {
                break;
            };
            self.emitted_ns = Some(p.stamp_ns);
            out.push(FrameSet {
                stamp_ns: p.stamp_ns,
                frames: self.cameras.iter().cloned().zip(p.frames).collect(),
            });
        }
        out
    }

    fn settled(&self, p: &Pending) -> bool {
        if self.newest_ns.saturating_sub(p.stamp_ns) > self.max_wait_ns {
            return true;
        }
        let horizon = p.stamp_ns.saturating_add(self.tolerance_ns);
        p.frames
            .iter()
            .zip(&self.last)
            .all(|(f, last)| f.is_some() || last.is_some_and(|l| l > horizon))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn frame(cam: &str, stamp_ns: u64) -> CameraBlobs {
        CameraBlobs {
            cam: cam.into(),
            seq: stamp_ns / MS,
            stamp_ns,
            blobs: vec![],
            parts: vec![],
        }
    }

    fn matcher() -> Matcher {
        Matcher::new(vec!["cam0".into(), "cam1".into()], 16 * MS, 100 * MS)
    }

    fn complete(s: &FrameSet) -> bool {
        s.missing().next().is_none()
    }

    #[test]
    fn equal_stamps_pair_at_once() {
        let mut m = matcher();
        assert!(m.push(frame("cam0", 1000 * MS)).is_empty());
        let out = m.push(frame("cam1", 1000 * MS));
        assert_eq!(out.len(), 1);
        assert!(complete(&out[0]));
        assert_eq!(out[0].stamp_ns, 1000 * MS);
    }

    #[test]
    fn stamps_within_half_a_period_pair_and_the_closest_wins() {
        let mut m = matcher();
        m.push(frame("cam0", 1000 * MS));
        m.push(frame("cam0", 1033 * MS));
        let out = m.push(frame("cam1", 1030 * MS));
        // cam1 at 1030 pairs with cam0 at 1033; the 1000 set can no longer
        // get a cam1 frame and goes out first, marked.
        assert_eq!(out.len(), 2, "{out:?}");
        assert_eq!(out[0].missing().collect::<Vec<_>>(), vec!["cam1"]);
        assert!(complete(&out[1]));
        assert_eq!(out[1].stamp_ns, 1033 * MS);
    }

    #[test]
    fn a_silent_camera_is_named_after_the_wait_and_sets_recover() {
        let mut m = matcher();
        let mut sets = Vec::new();
        for i in 0..10 {
            sets.extend(m.push(frame("cam0", (1000 + 33 * i) * MS)));
        }
        assert!(!sets.is_empty(), "waits at most max_wait");
        assert!(sets.iter().all(|s| s.missing().eq(["cam1"])));
        // cam1 comes back.
        let t = 1000 + 33 * 10;
        sets.clear();
        sets.extend(m.push(frame("cam0", t * MS)));
        sets.extend(m.push(frame("cam1", t * MS)));
        assert!(sets.last().is_some_and(complete), "{sets:?}");
    }

    #[test]
    fn late_unknown_and_duplicate_frames_are_counted() {
        let mut m = matcher();
        m.push(frame("cam0", 1000 * MS));
        m.push(frame("cam1", 1000 * MS));
        assert!(m.push(frame("cam1", 950 * MS)).is_empty());
        assert!(m.push(frame("cam9", 1100 * MS)).is_empty());
        m.push(frame("cam0", 1100 * MS));
        m.push(frame("cam0", 1101 * MS));
        assert_eq!(
            m.stats(),
            MatchStats {
                unknown_camera: 1,
                late: 1,
                duplicate: 1
            }
        );
    }

    #[test]
    fn three_cameras_wait_for_all() {
        let mut m = Matcher::new(vec!["a".into(), "b".into(), "c".into()], 16 * MS, 100 * MS);
        assert!(m.push(frame("a", 10 * MS)).is_empty());
        assert!(m.push(frame("c", 10 * MS)).is_empty());
        let out = m.push(frame("b", 10 * MS));
        assert_eq!(out.len(), 1);
        assert!(complete(&out[0]));
    }
}
