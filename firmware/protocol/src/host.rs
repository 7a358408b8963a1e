//! Host → bench messages and their payload layouts.

use crate::error::DecodeError;
use crate::types::{ChannelMode, Limits, Version};
use crate::wire::{Reader, Writer};
use crate::{Message, MAX_CHANNELS};

/// A message from the host (the valve gateway) to the bench.
///
/// Every host frame is answered by exactly one `Ack` or `Nak` carrying its
/// sequence number; some are also answered by a further message (noted below).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HostMsg {
    /// Start of a session. Answered by `Ack` then `HelloReply`. Resets the
    /// bench's record of host sequence numbers, so a restarted host may begin
    /// again at any number.
    Hello {
        /// The host software's version (for logs).
        host: Version,
        /// The protocol version the host speaks; must equal [`crate::PROTOCOL_VERSION`].
        protocol: u16,
    },
    /// Keep-alive. Any valid host frame feeds the bench's watchdog; send this
    /// when there is nothing else to say (every 100 ms is a good rate).
    Heartbeat,
    /// Put `channel` in `mode` for exactly `duration_ms` ticks, then `Hold`.
    /// `Ack` when accepted (it may wait in the bench's queue: inflations run
    /// one at a time), then a `Completion` when it ends.
    TimedCommand {
        channel: u8,
        mode: ChannelMode,
        duration_ms: u16,
    },
    /// Abort every command (each gets a `Completion` with `Outcome::Vented`)
    /// and exhaust every channel until commanded otherwise. Does not latch.
    VentAll,
    /// Software e-stop: like `VentAll`, and latches `FaultCode::HostEStop`.
    EStop,
    /// Clear a latched fault (refused while the e-stop input is active).
    /// Channels keep exhausting until commanded.
    Rearm,
    /// Beacon LED brightness, one PWM duty per colour (0 off, 255 full).
    Led { r: u8, g: u8, b: u8 },
    /// Replace the bench's limits. Refused unless they pass
    /// [`Limits::validate`], no budget is below its channel's current fill,
    /// and no command is running or queued.
    SetLimits(Limits),
    /// Ask for a `State` report now (answered by `Ack` then `State`).
    RequestState,
}

const HELLO: u8 = 0x01;
const HEARTBEAT: u8 = 0x02;
const TIMED: u8 = 0x03;
const VENT_ALL: u8 = 0x04;
const ESTOP: u8 = 0x05;
const REARM: u8 = 0x06;
const LED: u8 = 0x07;
const SET_LIMITS: u8 = 0x08;
const REQUEST_STATE: u8 = 0x09;

pub(crate) fn write_limits(w: &mut Writer<'_>, l: &Limits) {
    for &b in &l.budget_ms {
        w.u16(b);
    }
    w.u16(l.heartbeat_timeout_ms);
    w.u16(l.deflation_milli);
    w.u8(u8::from(l.fill_together));
}

pub(crate) fn read_limits(r: &mut Reader<'_>) -> Result<Limits, DecodeError> {
    let mut budget_ms = [0u16; MAX_CHANNELS];
    for b in &mut budget_ms {
        *b = r.u16()?;
    }
    Ok(Limits {
        budget_ms,
        heartbeat_timeout_ms: r.u16()?,
        deflation_milli: r.u16()?,
        fill_together: match r.u8()? {
            0 => false,
            1 => true,
            _ => return Err(DecodeError::BadValue),
        },
    })
}

pub(crate) fn write_version(w: &mut Writer<'_>, v: &Version) {
    w.u8(v.major);
    w.u8(v.minor);
    w.u8(v.patch);
}

pub(crate) fn read_version(r: &mut Reader<'_>) -> Result<Version, DecodeError> {
    Ok(Version {
        major: r.u8()?,
        minor: r.u8()?,
        patch: r.u8()?,
    })
}

impl Message for HostMsg {
    fn kind(&self) -> u8 {
        match self {
            HostMsg::Hello { .. } => HELLO,
            HostMsg::Heartbeat => HEARTBEAT,
            HostMsg::TimedCommand { .. } => TIMED,
            HostMsg::VentAll => VENT_ALL,
            HostMsg::EStop => ESTOP,
            HostMsg::Rearm => REARM,
            HostMsg::Led { .. } => LED,
            HostMsg::SetLimits(_) => SET_LIMITS,
            HostMsg::RequestState => REQUEST_STATE,
        }
    }

    fn write_payload(&self, w: &mut Writer<'_>) {
        match self {
            HostMsg::Hello { host, protocol } => {
                write_version(w, host);
                w.u16(*protocol);
            }
            HostMsg::TimedCommand {
                channel,
                mode,
                duration_ms,
            } => {
                w.u8(*channel);
                w.u8(mode.to_wire());
                w.u16(*duration_ms);
            }
            HostMsg::Led { r, g, b } => {
                w.u8(*r);
                w.u8(*g);
                w.u8(*b);
            }
            HostMsg::SetLimits(l) => write_limits(w, l),
            HostMsg::Heartbeat
            | HostMsg::VentAll
            | HostMsg::EStop
            | HostMsg::Rearm
            | HostMsg::RequestState => {}
        }
    }

    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError> {
        Ok(match kind {
            HELLO => HostMsg::Hello {
                host: read_version(r)?,
                protocol: r.u16()?,
            },
            HEARTBEAT => HostMsg::Heartbeat,
            TIMED => HostMsg::TimedCommand {
                channel: r.u8()?,
                mode: ChannelMode::from_wire(r.u8()?).ok_or(DecodeError::BadValue)?,
                duration_ms: r.u16()?,
            },
            VENT_ALL => HostMsg::VentAll,
            ESTOP => HostMsg::EStop,
            REARM => HostMsg::Rearm,
            LED => HostMsg::Led {
                r: r.u8()?,
                g: r.u8()?,
                b: r.u8()?,
            },
            SET_LIMITS => HostMsg::SetLimits(read_limits(r)?),
            REQUEST_STATE => HostMsg::RequestState,
            other => return Err(DecodeError::UnknownKind(other)),
        })
    }
}
