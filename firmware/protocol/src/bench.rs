//! Bench → host messages and their payload layouts.

use crate::error::DecodeError;
use crate::host::{read_limits, read_version, write_limits, write_version};
use crate::types::{
    ChannelMode, ChannelState, Counters, FaultCode, Fill, Limits, NakReason, Outcome, Version,
};
use crate::wire::{Reader, Writer};
use crate::{Message, MAX_CHANNELS};

/// A message from the bench to the host. The frame's own sequence number is
/// the bench's counter (one per frame sent, wrapping); the `seq` fields inside
/// refer to host frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchMsg {
    /// Answer to `Hello`; also sent unprompted once at boot.
    HelloReply {
        firmware: Version,
        /// [`crate::PROTOCOL_VERSION`] of the firmware.
        protocol: u16,
        /// How many channels the bench drives (at most [`MAX_CHANNELS`]).
        channels: u8,
        /// The limits in force.
        limits: Limits,
    },
    /// Host frame `seq` was accepted (a resend is acked again, not re-run).
    Ack { seq: u16 },
    /// Host frame `seq` was refused; nothing was done.
    Nak { seq: u16, reason: NakReason },
    /// The timed command sent in host frame `seq` has ended.
    Completion(Completion),
    /// Periodic (and on `RequestState`) snapshot of the bench.
    State(State),
    /// A fault happened (latching or not, see [`FaultCode::latches`]).
    Fault {
        code: FaultCode,
        /// The channel concerned, if any.
        channel: Option<u8>,
    },
}

/// The end of one timed command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Completion {
    /// Sequence number of the host frame that carried the command.
    pub seq: u16,
    pub channel: u8,
    pub mode: ChannelMode,
    /// Duration asked for, ms.
    pub requested_ms: u16,
    /// Ticks (ms) the valves were actually in `mode`; equals `requested_ms`
    /// when `outcome` is `Done`, less (possibly 0) when it was cut short.
    pub actual_ms: u16,
    /// The channel's fill estimate at the end.
    pub fill: Fill,
    pub outcome: Outcome,
}

/// A snapshot of the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct State {
    /// Milliseconds since boot (ticks), wrapping.
    pub uptime_ms: u32,
    /// Every channel slot; those at or past the bench's channel count stay
    /// `Hold` with zero fill.
    pub channels: [ChannelState; MAX_CHANNELS],
    /// The latched fault, if any.
    pub latched: Option<FaultCode>,
    /// Level of the hardware e-stop input.
    pub estop_input: bool,
    /// Accepted commands waiting for their turn.
    pub queued: u8,
    pub counters: Counters,
}

const HELLO_REPLY: u8 = 0x81;
const ACK: u8 = 0x82;
const NAK: u8 = 0x83;
const COMPLETION: u8 = 0x84;
const STATE: u8 = 0x85;
const FAULT: u8 = 0x86;

const NO_CHANNEL: u8 = 0xFF;

fn write_outcome(w: &mut Writer<'_>, o: Outcome) {
    let (tag, code) = match o {
        Outcome::Done => (0, 0),
        Outcome::Vented => (1, 0),
        Outcome::Faulted(c) => (2, c.to_wire()),
    };
    w.u8(tag);
    w.u8(code);
}

fn read_outcome(r: &mut Reader<'_>) -> Result<Outcome, DecodeError> {
    match (r.u8()?, r.u8()?) {
        (0, 0) => Ok(Outcome::Done),
        (1, 0) => Ok(Outcome::Vented),
        (2, c) => Ok(Outcome::Faulted(read_fault(c)?)),
        _ => Err(DecodeError::BadValue),
    }
}

fn read_fault(v: u8) -> Result<FaultCode, DecodeError> {
    FaultCode::from_wire(v).ok_or(DecodeError::BadValue)
}

fn read_mode(r: &mut Reader<'_>) -> Result<ChannelMode, DecodeError> {
    ChannelMode::from_wire(r.u8()?).ok_or(DecodeError::BadValue)
}

fn write_state(w: &mut Writer<'_>, s: &State) {
    w.u32(s.uptime_ms);
    for c in &s.channels {
        w.u8(c.mode.to_wire());
        w.u16(c.fill.0);
    }
    w.u8(s.latched.map_or(0, FaultCode::to_wire));
    w.u8(u8::from(s.estop_input));
    w.u8(s.queued);
    w.u32(s.counters.rx_corrupt);
    w.u32(s.counters.rx_dropped);
    w.u32(s.counters.tx_dropped);
}

fn read_state(r: &mut Reader<'_>) -> Result<State, DecodeError> {
    let uptime_ms = r.u32()?;
    let mut channels = [ChannelState::default(); MAX_CHANNELS];
    for c in &mut channels {
        c.mode = read_mode(r)?;
        c.fill = Fill(r.u16()?);
    }
    let latched = match r.u8()? {
        0 => None,
        v => Some(read_fault(v)?),
    };
    Ok(State {
        uptime_ms,
        channels,
        latched,
        estop_input: r.bool()?,
        queued: r.u8()?,
        counters: Counters {
            rx_corrupt: r.u32()?,
            rx_dropped: r.u32()?,
            tx_dropped: r.u32()?,
        },
    })
}

impl Message for BenchMsg {
    fn kind(&self) -> u8 {
        match self {
            BenchMsg::HelloReply { .. } => HELLO_REPLY,
            BenchMsg::Ack { .. } => ACK,
            BenchMsg::Nak { .. } => NAK,
            BenchMsg::Completion(_) => COMPLETION,
            BenchMsg::State(_) => STATE,
            BenchMsg::Fault { .. } => FAULT,
        }
    }

    fn write_payload(&self, w: &mut Writer<'_>) {
        match self {
            BenchMsg::HelloReply {
                firmware,
                protocol,
                channels,
                limits,
            } => {
                write_version(w, firmware);
                w.u16(*protocol);
                w.u8(*channels);
                write_limits(w, limits);
            }
            BenchMsg::Ack { seq } => w.u16(*seq),
            BenchMsg::Nak { seq, reason } => {
                w.u16(*seq);
                w.u8(reason.to_wire());
            }
            BenchMsg::Completion(c) => {
                w.u16(c.seq);
                w.u8(c.channel);
                w.u8(c.mode.to_wire());
                w.u16(c.requested_ms);
                w.u16(c.actual_ms);
                w.u16(c.fill.0);
                write_outcome(w, c.outcome);
            }
            BenchMsg::State(s) => write_state(w, s),
            BenchMsg::Fault { code, channel } => {
                w.u8(code.to_wire());
                w.u8(channel.unwrap_or(NO_CHANNEL));
            }
        }
    }

    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(match kind {
            HELLO_REPLY => BenchMsg::HelloReply {
                firmware: read_version(r)?,
                protocol: r.u16()?,
                channels: r.u8()?,
                limits: read_limits(r)?,
            },
            ACK => BenchMsg::Ack { seq: r.u16()? },
            NAK => BenchMsg::Nak {
                seq: r.u16()?,
                reason: NakReason::from_wire(r.u8()?).ok_or(DecodeError::BadValue)?,
            },
            COMPLETION => BenchMsg::Completion(Completion {
                seq: r.u16()?,
                channel: r.u8()?,
                mode: read_mode(r)?,
                requested_ms: r.u16()?,
                actual_ms: r.u16()?,
                fill: Fill(r.u16()?),
                outcome: read_outcome(r)?,
            }),
            STATE => BenchMsg::State(read_state(r)?),
            FAULT => BenchMsg::Fault {
                code: read_fault(r.u8()?)?,
                channel: match r.u8()? {
                    NO_CHANNEL => None,
                    c => Some(c),
                },
            },
            other => return Err(DecodeError::UnknownKind(other)),
        })
    }
}
