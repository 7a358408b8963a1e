//! What `<ns>/camera/<cam>/info` reports: frame rate, drops, detection
//! time, candidate counts and the source's state, kept by the capture and
//! detector threads.

use std::collections::VecDeque;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use paul_common::msg::{CameraState, CandidateCounts, SphereCandidates, TimingMs};

use paul_vision::detect::{FrameResult, Mode};

/// Frames kept for the detection-time figures.
const TIMING_WINDOW: usize = 300;
/// Span of the frame-rate figures.
const RATE_WINDOW: Duration = Duration::from_secs(3);

/// The counters, behind one lock (touched once per frame).
#[derive(Default)]
pub struct Stats(Mutex<Inner>);

#[derive(Default)]
struct Inner {
    state: Option<CameraState>,
    last_error: Option<String>,
    reopens: u64,
    size: (u32, u32),
    frames: u64,
    dropped: u64,
    detect_ms: VecDeque<f64>,
    frame_times: VecDeque<Instant>,
    tracking_frames: u64,
    full_frames: u64,
    candidates: [CandidateCounts; 3],
    images: u64,
    image_times: VecDeque<Instant>,
}

/// A snapshot of the counters.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    pub state: CameraState,
    pub last_error: Option<String>,
    pub reopens: u64,
    pub size: (u32, u32),
    pub fps: f64,
    pub frames: u64,
    pub dropped: u64,
    pub detect_ms: TimingMs,
    pub tracking_frames: u64,
    pub full_frames: u64,
    pub candidates: SphereCandidates,
    pub images: u64,
    pub image_fps: f64,
}

impl Stats {
    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Frames arrive.
    pub fn set_running(&self) {
        let mut s = self.lock();
        if s.state == Some(CameraState::Retrying) {
            s.reopens += 1;
        }
        s.state = Some(CameraState::Running);
    }

    /// The source failed: `why`.
    pub fn set_retrying(&self, why: String) {
        let mut s = self.lock();
        s.state = Some(CameraState::Retrying);
        s.last_error = Some(why);
    }

    /// A frame was dropped, never processed.
    pub fn count_drop(&self) {
        self.lock().dropped += 1;
    }

    pub fn dropped(&self) -> u64 {
        self.lock().dropped
    }

    /// A frame of `size` was processed in `detect_ms`.
    pub fn record_frame(&self, size: (u32, u32), result: &FrameResult, detect_ms: f64) {
        let now = Instant::now();
        let mut s = self.lock();
        s.size = size;
        s.frames += 1;
        push_window(&mut s.detect_ms, detect_ms, TIMING_WINDOW);
        push_times(&mut s.frame_times, now);
        match result.mode() {
            Mode::Tracking => s.tracking_frames += 1,
            Mode::Full => s.full_frames += 1,
        }
        for (c, r) in s.candidates.iter_mut().zip(&result.colours) {
            match r.candidates {
                0 => c.none += 1,
                1 => c.one += 1,
                _ => c.several += 1,
            }
            if r.detection.is_some() {
                c.found += 1;
            }
            c.last = r.candidates;
        }
    }

    /// A JPEG frame was published.
    pub fn record_image(&self) {
        let mut s = self.lock();
        s.images += 1;
        push_times(&mut s.image_times, Instant::now());
    }

    pub fn snapshot(&self) -> Snapshot {
        let s = self.lock();
        let [green, red, blue] = s.candidates;
        Snapshot {
            state: s.state.unwrap_or(CameraState::Opening),
            last_error: s.last_error.clone(),
            reopens: s.reopens,
            size: s.size,
            fps: rate(&s.frame_times),
            frames: s.frames,
            dropped: s.dropped,
            detect_ms: timing(&s.detect_ms),
            tracking_frames: s.tracking_frames,
            full_frames: s.full_frames,
            candidates: SphereCandidates { green, red, blue },
            images: s.images,
            image_fps: rate(&s.image_times),
        }
    }
}

fn push_window(w: &mut VecDeque<f64>, v: f64, cap: usize) {
    if w.len() == cap {
        w.pop_front();
    }
    w.push_back(v);
}

fn push_times(w: &mut VecDeque<Instant>, now: Instant) {
    w.push_back(now);
    while w
        .front()
        .is_some_and(|t| now.duration_since(*t) > RATE_WINDOW)
    {
        w.pop_front();
    }
}

/// Events per second over the window (0 with fewer than two, or when the
/// last one is older than the window).
fn rate(times: &VecDeque<Instant>) -> f64 {
    match (times.front(), times.back()) {
        (Some(a), Some(b)) if times.len() >= 2 && b.elapsed() <= RATE_WINDOW => {
            let span = b.duration_since(*a).as_secs_f64();
            if span > 0.0 {
                (times.len() - 1) as f64 / span
            } else {
                0.0
            }
        }
        _ => 0.0,
    }
}

/// Mean, median, 99th percentile and maximum of the window.
pub fn timing(w: &VecDeque<f64>) -> TimingMs {
    if w.is_empty() {
        return TimingMs::default();
    }
    let mut sorted: Vec<f64> = w.iter().copied().collect();
    sorted.sort_by(f64::total_cmp);
    let pick = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
    TimingMs {
        last: *w.back().unwrap_or(&0.0),
        mean: sorted.iter().sum::<f64>() / sorted.len() as f64,
        p50: pick(0.5),
        p99: pick(0.99),
        max: sorted[sorted.len() - 1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_figures_over_the_window() {
        let w: VecDeque<f64> = (1..=100).map(f64::from).collect();
        let t = timing(&w);
        assert_eq!((t.last, t.max), (100.0, 100.0));
        assert_eq!(t.mean, 50.5);
        assert!((t.p50 - 50.5).abs() <= 0.5, "{t:?}");
        assert_eq!(t.p99, 99.0);
        assert_eq!(timing(&VecDeque::new()), TimingMs::default());
    }

    #[test]
    fn states_and_reopens() {
        let s = Stats::default();
        assert_eq!(s.snapshot().state, CameraState::Opening);
        s.set_running();
        s.set_retrying("gone".into());
        assert_eq!(s.snapshot().last_error.as_deref(), Some("gone"));
        s.set_running();
        let snap = s.snapshot();
        assert_eq!((snap.state, snap.reopens), (CameraState::Running, 1));
    }
}
