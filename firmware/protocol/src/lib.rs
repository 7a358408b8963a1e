//! Wire protocol between the host (valve gateway) and the valve bench
//! (Arduino Due firmware, or its emulator). `no_std`, no allocation.
//!
//! # Frames
//!
//! A frame is `seq: u16 LE`, `kind: u8`, a fixed-size little-endian payload
//! for that kind, and a CRC-32C (`u32 LE`) over all of it; the whole is COBS
//! encoded and ended by one 0x00 byte. Host kinds are `0x01..`, bench kinds
//! `0x81..`, so a frame is never mistaken for one of the other direction.
//! Each side numbers its own frames; `Ack`, `Nak` and `Completion` name the
//! host frame they answer.
//!
//! Payloads (little-endian; `limits` = 12 × `budget_ms: u16`,
//! `heartbeat_timeout_ms: u16`, `deflation_milli: u16`,
//! `fill_together: u8` (0 one inflation at a time, 1 every channel's
//! inflation at once; since protocol 2); `version` = 3 × `u8`;
//! mode 0 hold / 1 inflate / 2 exhaust; fault and reason codes as in
//! [`FaultCode::to_wire`] and [`NakReason::to_wire`]):
//!
//! | kind | message | payload |
//! |---|---|---|
//! | 0x01 | `Hello` | version, `protocol: u16` |
//! | 0x02 | `Heartbeat` | — |
//! | 0x03 | `TimedCommand` | `channel: u8`, `mode: u8`, `duration_ms: u16` |
//! | 0x04 / 0x05 / 0x06 | `VentAll` / `EStop` / `Rearm` | — |
//! | 0x07 | `Led` | `r, g, b: u8` |
//! | 0x08 | `SetLimits` | limits |
//! | 0x09 | `RequestState` | — |
//! | 0x81 | `HelloReply` | version, `protocol: u16`, `channels: u8`, limits |
//! | 0x82 | `Ack` | `seq: u16` |
//! | 0x83 | `Nak` | `seq: u16`, `reason: u8` |
//! | 0x84 | `Completion` | `seq: u16`, `channel: u8`, `mode: u8`, `requested_ms: u16`, `actual_ms: u16`, `fill: u16`, outcome tag `u8` (0 done, 1 vented, 2 faulted), fault code `u8` (0 unless faulted) |
//! | 0x85 | `State` | `uptime_ms: u32`, 12 × (`mode: u8`, `fill: u16`), latched fault `u8` (0 none), `estop_input: u8`, `queued: u8`, `rx_corrupt, rx_dropped, tx_dropped: u32` |
//! | 0x86 | `Fault` | `code: u8`, `channel: u8` (0xFF none) |
//!
//! Fills are tenths of a ms-eq ([`Fill`]). A payload of the wrong length, or
//! a field out of range, rejects the frame.
//!
//! # Use
//!
//! ```
//! use paul_protocol::{encode, BenchMsg, ChannelMode, Decoder, HostMsg, MAX_ENCODED_LEN};
//!
//! // host side: encode a command
//! let mut buf = [0u8; MAX_ENCODED_LEN];
//! let cmd = HostMsg::TimedCommand { channel: 4, mode: ChannelMode::Inflate, duration_ms: 250 };
//! let n = encode(&cmd, 17, &mut buf).unwrap();
//!
//! // bench side: decode the byte stream
//! let mut dec = Decoder::<HostMsg>::new();
//! let frames: Vec<_> = dec.feed(&buf[..n]).collect();
//! assert_eq!(frames[0].unwrap().msg, cmd);
//! # let _ = BenchMsg::Ack { seq: 17 };
//! ```
#![cfg_attr(not(test), no_std)]

mod bench;
mod cobs;
mod error;
mod frame;
mod host;
mod types;
mod wire;

#[cfg(test)]
mod tests;

pub use bench::{BenchMsg, Completion, State};
pub use error::DecodeError;
pub use frame::{decode_frame, encode, Decoder, DecoderStats, EncodeError, Feed, Frame};
pub use host::HostMsg;
pub use types::{
    Baud, BaudError, ChannelMode, ChannelState, Counters, FaultCode, Fill, Limits, LimitsError,
    NakReason, Outcome, Version, DEFAULT_BUDGET_MS, DEFAULT_DEFLATION_MILLI,
    DEFAULT_HEARTBEAT_TIMEOUT_MS, HARD_BUDGET_CAP_MS, MAX_DEFLATION_MILLI,
    MAX_HEARTBEAT_TIMEOUT_MS, MIN_DEFLATION_MILLI, MIN_HEARTBEAT_TIMEOUT_MS,
};
pub use wire::{Reader, Writer};

/// Version of this protocol; `Hello` and `HelloReply` carry it.
/// 2 added `fill_together` to the limits.
pub const PROTOCOL_VERSION: u16 = 2;
/// Most channels a bench can drive (PAUL uses [`paul::CHANNELS`]).
pub const MAX_CHANNELS: usize = 12;

/// The PAUL arm's layout: three segments of three bladders, channel
/// `c = BLADDERS_PER_SEGMENT * segment + bladder`. The one definition, for
/// the board binary, the default rig file, the simulated arm and the code
/// that works in fixed dimensions (the solver's 9-D trees). Exhaust against
/// inflation at 1.2 bar is [`DEFAULT_DEFLATION_MILLI`] (the paper's §4.3).
pub mod paul {
    /// Segments of the arm.
    pub const SEGMENTS: usize = 3;
    /// Bladders (valve channels) per segment.
    pub const BLADDERS_PER_SEGMENT: usize = 3;
    /// Valve channels of the arm.
    pub const CHANNELS: usize = SEGMENTS * BLADDERS_PER_SEGMENT;
    /// The deflation factor as a ratio (1.45).
    pub const DEFLATION_FACTOR: f64 = super::DEFAULT_DEFLATION_MILLI as f64 / 1000.0;
}
/// The baud rate a host must never open the bench's port at: opening and
/// closing an Arduino Due's programming port at 1200 baud erases its flash.
/// [`Baud`] cannot hold it.
pub const ERASE_BAUD: u32 = 1200;
/// Largest payload of any message kind, bytes.
pub const MAX_PAYLOAD_LEN: usize = 64;
/// Largest frame before COBS: header (3) + payload + CRC (4).
pub const MAX_RAW_LEN: usize = 3 + MAX_PAYLOAD_LEN + 4;
/// Largest frame on the wire, COBS overhead and delimiter included: a buffer
/// of this size always holds one encoded frame.
pub const MAX_ENCODED_LEN: usize = MAX_RAW_LEN + MAX_RAW_LEN / 254 + 2;

/// CRC-32C (Castagnoli): Hamming distance 6 at these frame lengths.
pub(crate) const CRC: crc::Crc<u32> = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);

/// A message type that can be framed: [`HostMsg`] or [`BenchMsg`].
pub trait Message: Sized {
    /// The kind byte of this message.
    fn kind(&self) -> u8;
    /// Writes the payload (fixed size per kind, at most [`MAX_PAYLOAD_LEN`]).
    fn write_payload(&self, w: &mut Writer<'_>);
    /// Reads a payload of kind `kind`; the caller checks nothing is left over.
    fn read_payload(kind: u8, r: &mut Reader<'_>) -> Result<Self, DecodeError>;
}
