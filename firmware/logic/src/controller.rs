//! The bench controller: state, public API, the millisecond tick and the
//! outgoing frame queue. Host frame handling is in `host.rs`, command
//! scheduling and valve accounting in `run.rs`.

use paul_protocol::{
    encode, BenchMsg, ChannelMode, ChannelState, Counters, DecodeError, Decoder, FaultCode, Frame,
    HostMsg, Limits, State, MAX_CHANNELS, MAX_ENCODED_LEN,
};

use crate::config::{Config, ConfigError};
use crate::fill::Fills;
use crate::fixed::FixedVec;
use crate::seq::SeqTracker;

/// Accepted timed commands that can wait for their turn.
pub const COMMAND_QUEUE_LEN: usize = 16;
/// Outgoing frames held until the caller drains them.
pub const TX_QUEUE_LEN: usize = 32;

/// A timed command, waiting or running.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct Command {
    pub(crate) seq: u16,
    pub(crate) channel: u8,
    pub(crate) mode: ChannelMode,
    pub(crate) duration_ms: u16,
    /// Ticks run so far.
    pub(crate) elapsed_ms: u16,
}

/// The valve-bench controller, a pure state machine with no I/O.
///
/// The caller (board firmware or emulator) runs this loop:
/// - feed received bytes with [`Controller::on_bytes`] (or decoded frames with
///   [`Controller::on_frame`] and errors with [`Controller::on_rx_error`]);
/// - call [`Controller::tick`] every millisecond with its clock;
/// - report the e-stop input level with [`Controller::estop_input`];
/// - after each of those, apply [`Controller::outputs`] and [`Controller::led`]
///   to the hardware, and send what [`Controller::poll_transmit`] gives.
///
/// Whatever the host says, the controller keeps at most one channel
/// inflating (unless the limits let bladders fill together), never lets a
/// fill estimate pass its budget, vents everything
/// and latches a fault on heartbeat loss, e-stop input or host `EStop`.
pub struct Controller {
    pub(crate) channels: u8,
    pub(crate) firmware: paul_protocol::Version,
    pub(crate) limits: Limits,
    pub(crate) fills: Fills,
    /// What each idle channel does (`Hold`, or `Exhaust` after venting).
    pub(crate) rest: [ChannelMode; MAX_CHANNELS],
    pub(crate) active: [Option<Command>; MAX_CHANNELS],
    pub(crate) queue: FixedVec<Command, COMMAND_QUEUE_LEN>,
    pub(crate) latched: Option<FaultCode>,
    pub(crate) estop: bool,
    pub(crate) led: [u8; 3],
    pub(crate) seq: SeqTracker,
    /// Time of the last valid host frame; `None` until one arrives, and again
    /// after the heartbeat timeout tripped.
    pub(crate) last_rx_ms: Option<u32>,
    pub(crate) start_ms: u32,
    pub(crate) now_ms: u32,
    state_period_ms: u16,
    last_state_ms: u32,
    decoder: Decoder<HostMsg>,
    pub(crate) counters: Counters,
    tx: FixedVec<Frame<BenchMsg>, TX_QUEUE_LEN>,
    tx_seq: u16,
}

impl Controller {
    /// A controller at boot: every channel exhausting, nothing latched, the
    /// heartbeat watchdog unarmed until the first valid host frame, and a
    /// `HelloReply` queued.
    pub fn new(config: Config) -> Result<Self, ConfigError> {
        config.validate()?;
        let mut c = Controller {
            channels: config.channels,
            firmware: config.firmware,
            limits: config.limits,
            fills: Fills::new(
                &config.limits,
                if config.assume_full_at_boot {
                    usize::from(config.channels)
                } else {
                    0
                },
            ),
            rest: [ChannelMode::Exhaust; MAX_CHANNELS],
            active: [None; MAX_CHANNELS],
            queue: FixedVec::new(),
            latched: None,
            estop: false,
            led: [0; 3],
            seq: SeqTracker::new(),
            last_rx_ms: None,
            start_ms: config.start_ms,
            now_ms: config.start_ms,
            state_period_ms: config.state_period_ms,
            last_state_ms: config.start_ms,
            decoder: Decoder::new(),
            counters: Counters::default(),
            tx: FixedVec::new(),
            tx_seq: 0,
        };
        for ch in usize::from(c.channels)..MAX_CHANNELS {
            c.rest[ch] = ChannelMode::Hold;
        }
        c.send(c.hello_reply());
        Ok(c)
    }

    /// Feeds received bytes through the controller's own decoder; each
    /// complete frame is handled as by [`Controller::on_frame`].
    pub fn on_bytes(&mut self, bytes: &[u8], now_ms: u32) {
        for &b in bytes {
            match self.decoder.push(b) {
                Some(Ok(frame)) => self.on_frame(frame, now_ms),
                Some(Err(e)) => self.on_rx_error(e),
                None => {}
            }
        }
    }

    /// Counts a frame the caller's own decoder rejected (reported in `State`).
    pub fn on_rx_error(&mut self, err: DecodeError) {
        let c = &mut self.counters;
        match err {
            DecodeError::Overflow => c.rx_dropped = c.rx_dropped.wrapping_add(1),
            _ => c.rx_corrupt = c.rx_corrupt.wrapping_add(1),
        }
    }

    /// Advances to `now_ms` (a wrapping millisecond clock), one tick per
    /// elapsed millisecond: running commands advance and may complete,
    /// queued ones start, the heartbeat watchdog and periodic `State` run.
    /// A clock that goes backwards is ignored.
    pub fn tick(&mut self, now_ms: u32) {
        let elapsed = now_ms.wrapping_sub(self.now_ms) as i32;
        for _ in 0..elapsed.max(0) {
            self.now_ms = self.now_ms.wrapping_add(1);
            self.step();
        }
    }

    fn step(&mut self) {
        self.advance_channels();
        if let Some(last) = self.last_rx_ms {
            let silent = self.now_ms.wrapping_sub(last) as i32;
            if silent >= i32::from(self.limits.heartbeat_timeout_ms) {
                self.last_rx_ms = None;
                self.trip(FaultCode::HeartbeatTimeout, None);
            }
        }
        self.start_queued();
        let period = u32::from(self.state_period_ms);
        if period > 0 && self.now_ms.wrapping_sub(self.last_state_ms) >= period {
            self.last_state_ms = self.now_ms;
            // Periodic reports give way when the queue is filling up.
            if self.tx.len() < TX_QUEUE_LEN / 2 {
                self.send(BenchMsg::State(self.state()));
            }
        }
    }

    /// Reports the hardware e-stop input level (call on every change, or
    /// every loop). Going active vents everything and latches
    /// `FaultCode::EStopInput`; `Rearm` is refused while it stays active.
    pub fn estop_input(&mut self, active: bool) {
        let rising = active && !self.estop;
        self.estop = active;
        if rising {
            self.trip(FaultCode::EStopInput, None);
        }
    }

    /// The valve mode each channel must be driven to now. Channels at or past
    /// the configured count are always `Hold`.
    pub fn outputs(&self) -> [ChannelMode; MAX_CHANNELS] {
        core::array::from_fn(|c| self.mode(c))
    }

    pub(crate) fn mode(&self, c: usize) -> ChannelMode {
        self.active[c].map_or(self.rest[c], |cmd| cmd.mode)
    }

    /// Beacon LED PWM duties `[r, g, b]`, 0 to 255.
    pub fn led(&self) -> [u8; 3] {
        self.led
    }

    /// The latched fault, if any.
    pub fn latched(&self) -> Option<FaultCode> {
        self.latched
    }

    /// The limits in force.
    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Whether channel `c`'s fill estimate is within its budget (always true;
    /// exposed so tests and emulators can check it exactly, without rounding).
    pub fn within_budget(&self, c: usize) -> bool {
        self.fills.units(c) <= u32::from(self.limits.budget_ms[c]) * self.fills.per_ms_eq()
    }

    /// A snapshot, as sent in `State` reports.
    pub fn state(&self) -> State {
        State {
            uptime_ms: self.now_ms.wrapping_sub(self.start_ms),
            channels: core::array::from_fn(|c| ChannelState {
                mode: self.mode(c),
                fill: self.fills.report(c),
            }),
            latched: self.latched,
            estop_input: self.estop,
            queued: self.queue.len() as u8,
            counters: self.counters,
        }
    }

    pub(crate) fn hello_reply(&self) -> BenchMsg {
        BenchMsg::HelloReply {
            firmware: self.firmware,
            protocol: paul_protocol::PROTOCOL_VERSION,
            channels: self.channels,
            limits: self.limits,
        }
    }

    /// Queues an outgoing message with the next bench sequence number; a full
    /// queue drops it and counts it in `tx_dropped`.
    pub(crate) fn send(&mut self, msg: BenchMsg) {
        let frame = Frame {
            seq: self.tx_seq,
            msg,
        };
        self.tx_seq = self.tx_seq.wrapping_add(1);
        if self.tx.push(frame).is_err() {
            self.counters.tx_dropped = self.counters.tx_dropped.wrapping_add(1);
        }
    }

    /// Takes the oldest outgoing frame.
    pub fn pop_outgoing(&mut self) -> Option<Frame<BenchMsg>> {
        self.tx.remove(0)
    }

    /// Takes the oldest outgoing frame and encodes it into `buf`; returns the
    /// number of bytes to send (a whole frame, delimiter included).
    pub fn poll_transmit(&mut self, buf: &mut [u8; MAX_ENCODED_LEN]) -> Option<usize> {
        let frame = self.pop_outgoing()?;
        match encode(&frame.msg, frame.seq, buf) {
            Ok(n) => Some(n),
            // Cannot happen: every frame fits MAX_ENCODED_LEN (tested in
            // paul-protocol). Counted rather than panicking on the board.
            Err(_) => {
                self.counters.tx_dropped = self.counters.tx_dropped.wrapping_add(1);
                None
            }
        }
    }
}
