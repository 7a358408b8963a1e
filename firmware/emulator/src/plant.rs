//! What the bench's valves drive. The emulator hands the valve outputs to a
//! [`Plant`] every simulated millisecond; the simulated arm is one, and
//! [`RecordingPlant`] (air bookkeeping and a log of every valve opening) is
//! the trivial one tests use.

use std::time::Instant;

use paul_protocol::{ChannelMode, MAX_CHANNELS};

/// The bench's outputs during one millisecond.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Outputs {
    /// Valve mode per channel slot; slots at or past `channels` stay `Hold`.
    pub valves: [ChannelMode; MAX_CHANNELS],
    /// Channels the bench drives.
    pub channels: usize,
    /// Beacon LED PWM duties `[r, g, b]`, 0 to 255.
    pub led: [u8; 3],
}

impl Outputs {
    /// The driven channels' modes.
    pub fn modes(&self) -> &[ChannelMode] {
        &self.valves[..self.channels]
    }
}

/// Something the valves act on.
pub trait Plant: Send + 'static {
    /// The valves were in `outputs` during the simulated millisecond that
    /// ends at `now_ms` (ms since the bench booted). Called once per
    /// millisecond, in order, with no gaps; keep it short (it runs on the
    /// bench's 1 kHz loop).
    fn apply(&mut self, now_ms: u64, outputs: &Outputs);
}

/// One contiguous stretch of a channel in `Inflate` or `Exhaust`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Opening {
    pub channel: usize,
    pub mode: ChannelMode,
    /// First simulated ms in this mode (its `apply` time).
    pub start_ms: u64,
    /// Number of ms in this mode; grows while the opening lasts.
    pub ms: u64,
    /// Whether the valve is still in this mode.
    pub open: bool,
    /// Real time it lasted, µs, from the `apply` that began it to the one
    /// that ended it (what a stopwatch on the valve would show); 0 while
    /// `open`.
    pub wall_us: u64,
    /// Real instant of the `apply` that began it.
    pub began_at: Instant,
}

/// A plant that keeps an air estimate per bladder and a log of every valve
/// opening, and checks the bench's rules from the outside.
#[derive(Debug, Clone)]
pub struct RecordingPlant {
    /// Air per channel, ms-eq: +1 per ms of inflation, −1/deflation factor
    /// per ms of exhaust, never below 0.
    pub fills_ms: Vec<f64>,
    /// Every opening, in the order they began.
    pub openings: Vec<Opening>,
    /// Most channels seen inflating in the same millisecond.
    pub max_inflating_at_once: usize,
    /// Most bladders of one segment seen holding air (≥ 0.5 ms-eq) at once.
    pub max_inflated_per_segment: usize,
    /// Last LED duties.
    pub led: [u8; 3],
    /// Last `apply` time.
    pub now_ms: u64,
    deflation_factor: f64,
    bladders_per_segment: usize,
    current: Vec<Option<usize>>,
}

impl RecordingPlant {
    /// `channels` bladders, `bladders_per_segment` to a segment, emptying
    /// `deflation_factor` times slower than they fill.
    pub fn new(channels: usize, bladders_per_segment: usize, deflation_factor: f64) -> Self {
        RecordingPlant {
            fills_ms: vec![0.0; channels],
            openings: Vec::new(),
            max_inflating_at_once: 0,
            max_inflated_per_segment: 0,
            led: [0; 3],
            now_ms: 0,
            deflation_factor,
            bladders_per_segment: bladders_per_segment.max(1),
            current: vec![None; channels],
        }
    }

    /// PAUL: 9 channels, 3 per segment, deflation factor 1.45.
    pub fn paul() -> Self {
        use paul_protocol::paul;
        Self::new(
            paul::CHANNELS,
            paul::BLADDERS_PER_SEGMENT,
            paul::DEFLATION_FACTOR,
        )
    }

    /// Openings in `mode` that began at or after `since_ms`.
    pub fn openings_since(&self, since_ms: u64, mode: ChannelMode) -> Vec<Opening> {
        self.openings
            .iter()
            .filter(|o| o.start_ms >= since_ms && o.mode == mode)
            .copied()
            .collect()
    }

    /// Total ms channel `c` spent inflating.
    pub fn inflated_ms(&self, c: usize) -> u64 {
        self.openings
            .iter()
            .filter(|o| o.channel == c && o.mode == ChannelMode::Inflate)
            .map(|o| o.ms)
            .sum()
    }
}

impl Plant for RecordingPlant {
    fn apply(&mut self, now_ms: u64, outputs: &Outputs) {
        self.now_ms = now_ms;
        let wall = Instant::now();
        self.led = outputs.led;
        let mut inflating = 0;
        for c in 0..self.fills_ms.len().min(outputs.channels) {
            let mode = outputs.valves[c];
            match mode {
                ChannelMode::Inflate => {
                    self.fills_ms[c] += 1.0;
                    inflating += 1;
                }
                ChannelMode::Exhaust => {
                    self.fills_ms[c] = (self.fills_ms[c] - 1.0 / self.deflation_factor).max(0.0)
                }
                ChannelMode::Hold => {}
            }
            let cur = self.current[c].filter(|&i| self.openings[i].mode == mode);
            match cur {
                Some(i) => self.openings[i].ms += 1,
                None => {
                    if let Some(i) = self.current[c].take() {
                        let o = &mut self.openings[i];
                        o.open = false;
                        o.wall_us = wall.duration_since(o.began_at).as_micros() as u64;
                    }
                    if mode != ChannelMode::Hold {
                        self.current[c] = Some(self.openings.len());
                        self.openings.push(Opening {
                            channel: c,
                            mode,
                            start_ms: now_ms,
                            ms: 1,
                            open: true,
                            wall_us: 0,
                            began_at: wall,
                        });
                    }
                }
            }
        }
        self.max_inflating_at_once = self.max_inflating_at_once.max(inflating);
        for seg in self.fills_ms.chunks(self.bladders_per_segment) {
            let n = seg.iter().filter(|&&f| f >= 0.5).count();
            self.max_inflated_per_segment = self.max_inflated_per_segment.max(n);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out(modes: &[ChannelMode]) -> Outputs {
        let mut valves = [ChannelMode::Hold; MAX_CHANNELS];
        valves[..modes.len()].copy_from_slice(modes);
        Outputs {
            valves,
            channels: 9,
            led: [0; 3],
        }
    }

    #[test]
    fn records_openings_and_air() {
        use ChannelMode::*;
        let mut p = RecordingPlant::paul();
        for t in 1..=100 {
            p.apply(t, &out(&[Inflate]));
        }
        for t in 101..=245 {
            p.apply(t, &out(&[Exhaust]));
        }
        p.apply(246, &out(&[Hold]));
        assert!(p.fills_ms[0].abs() < 1e-9, "{}", p.fills_ms[0]);
        assert_eq!(p.openings.len(), 2);
        assert_eq!((p.openings[0].start_ms, p.openings[0].ms), (1, 100));
        assert_eq!((p.openings[1].start_ms, p.openings[1].ms), (101, 145));
        assert!(!p.openings[1].open);
        assert_eq!(p.inflated_ms(0), 100);
        assert_eq!(p.max_inflating_at_once, 1);
        assert_eq!(p.max_inflated_per_segment, 1);
    }
}
