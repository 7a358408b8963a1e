//! Test harness: a controller with a host-side sequence counter, a clock and
//! a record of every frame it sent, a plant's true fill to hold the estimate
//! against, and the safety invariants checked after every tick.

use crate::{Config, Controller};
use paul_protocol::{BenchMsg, ChannelMode, Completion, Frame, HostMsg, MAX_CHANNELS};

pub struct Bench {
    pub c: Controller,
    pub now: u32,
    pub seq: u16,
    /// Frames sent by the controller and not yet looked at.
    pub out: Vec<BenchMsg>,
    /// Send a `Heartbeat` every 100 ms of `tick` (on by default).
    pub keepalive: bool,
    /// Frames given to `on_frame` so far.
    pub frames_sent: usize,
    /// A plant's true fill per channel, ms-eq: the inflate valves open at
    /// once share the supply (each gets `1 / open` of full flow), exhaust
    /// runs at the deflation factor. The estimate must never fall below it.
    pub plant: [f64; MAX_CHANNELS],
}

impl Bench {
    /// Empty bladders at boot, default limits, no periodic state reports.
    pub fn new() -> Self {
        Self::with(Config {
            assume_full_at_boot: false,
            state_period_ms: 0,
            ..Config::default()
        })
    }

    pub fn with(config: Config) -> Self {
        let mut b = Bench {
            c: Controller::new(config).unwrap(),
            now: config.start_ms,
            seq: 0,
            out: Vec::new(),
            keepalive: true,
            frames_sent: 0,
            plant: [0.0; MAX_CHANNELS],
        };
        if config.assume_full_at_boot {
            for c in 0..usize::from(config.channels) {
                b.plant[c] = f64::from(config.limits.budget_ms[c]);
            }
        }
        b.drain();
        b
    }

    /// Sends `msg` with the next host sequence number; returns that number.
    pub fn send(&mut self, msg: HostMsg) -> u16 {
        self.seq = self.seq.wrapping_add(1);
        self.send_seq(self.seq, msg);
        self.seq
    }

    pub fn send_seq(&mut self, seq: u16, msg: HostMsg) {
        self.frames_sent += 1;
        self.c.on_frame(Frame { seq, msg }, self.now);
        self.collect();
    }

    /// Sends a timed command.
    pub fn timed(&mut self, channel: u8, mode: ChannelMode, duration_ms: u16) -> u16 {
        self.send(HostMsg::TimedCommand {
            channel,
            mode,
            duration_ms,
        })
    }

    /// Without the keep-alive heartbeats.
    pub fn silent() -> Self {
        let mut b = Self::new();
        b.keepalive = false;
        b
    }

    /// Advances `ms` single ticks, checking the safety invariants after each.
    pub fn tick(&mut self, ms: u32) {
        for _ in 0..ms {
            self.now = self.now.wrapping_add(1);
            // The outputs in force during this millisecond, as the tick counts them.
            let out = self.c.outputs();
            let exhaust = 1000.0 / f64::from(self.c.limits().deflation_milli);
            self.c.tick(self.now);
            let open = out.iter().filter(|&&m| m == ChannelMode::Inflate).count();
            for (fill, mode) in self.plant.iter_mut().zip(out) {
                match mode {
                    ChannelMode::Inflate => *fill += 1.0 / open as f64,
                    ChannelMode::Exhaust => *fill = (*fill - exhaust).max(0.0),
                    ChannelMode::Hold => {}
                }
            }
            self.collect();
            self.check_invariants();
            if self.keepalive && self.now % 100 == 0 {
                self.send(HostMsg::Heartbeat);
            }
        }
    }

    pub fn check_invariants(&self) {
        let out = self.c.outputs();
        let inflating = out.iter().filter(|&&m| m == ChannelMode::Inflate).count();
        if !self.c.limits().fill_together {
            assert!(inflating <= 1, "{inflating} channels inflating: {out:?}");
        }
        if self.c.latched().is_some() {
            assert_eq!(inflating, 0, "inflating while latched");
        }
        for c in 0..MAX_CHANNELS {
            assert!(self.c.within_budget(c), "channel {c} past its budget");
            let estimate = f64::from(self.c.fills.units(c)) / f64::from(self.c.fills.per_ms_eq());
            assert!(
                estimate >= self.plant[c] - 1e-6,
                "channel {c}: estimate {estimate} ms-eq below the plant's {}",
                self.plant[c]
            );
        }
    }

    fn collect(&mut self) {
        while let Some(f) = self.c.pop_outgoing() {
            self.out.push(f.msg);
        }
    }

    /// Takes every frame sent so far.
    pub fn drain(&mut self) -> Vec<BenchMsg> {
        self.collect();
        std::mem::take(&mut self.out)
    }

    pub fn mode(&self, c: usize) -> ChannelMode {
        self.c.outputs()[c]
    }

    /// Fill of channel `c` in tenths of ms-eq.
    pub fn fill(&self, c: usize) -> u16 {
        self.c.state().channels[c].fill.0
    }
}

/// The completion reports among the bench's replies.
pub fn completions(out: &[BenchMsg]) -> Vec<Completion> {
    out.iter()
        .filter_map(|m| match m {
            BenchMsg::Completion(c) => Some(*c),
            _ => None,
        })
        .collect()
}
