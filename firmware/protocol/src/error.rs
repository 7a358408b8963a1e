//! Why a received frame or payload was rejected: what the frame decoder and
//! the payload readers ([`crate::wire::Reader`]) both report.

/// Why a received frame was rejected. The decoder has already resynchronised
/// (it drops the frame and starts afresh at the next 0x00).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// More than [`MAX_ENCODED_LEN`](crate::MAX_ENCODED_LEN) bytes without a delimiter: dropped.
    #[error("frame too long, dropped")]
    Overflow,
    /// Not valid COBS.
    #[error("invalid COBS encoding")]
    Cobs,
    /// Shorter than a header plus CRC.
    #[error("frame too short")]
    TooShort,
    /// CRC mismatch.
    #[error("CRC mismatch")]
    Crc,
    /// A message kind this side does not receive.
    #[error("unknown message kind {0:#04x}")]
    UnknownKind(u8),
    /// Payload length does not match its kind.
    #[error("payload length does not match message kind")]
    BadLength,
    /// A field holds a value outside its range (an enum tag, a flag).
    #[error("field value out of range")]
    BadValue,
}
