//! Framing: `encode` turns a message into bytes for the wire, `Decoder`
//! turns a byte stream back into frames, resynchronising after garbage.

use crate::cobs;
use crate::error::DecodeError;
use crate::wire::{Reader, Writer};
use crate::{Message, CRC, MAX_ENCODED_LEN, MAX_RAW_LEN};

/// A decoded frame: the sender's sequence number and the message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<M> {
    pub seq: u16,
    pub msg: M,
}

/// Why `encode` failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum EncodeError {
    /// The output buffer is too small; [`MAX_ENCODED_LEN`] always suffices.
    #[error("output buffer too small: {needed} bytes needed")]
    BufferTooSmall { needed: usize },
}

/// Encodes `msg` with sequence number `seq` into `out` as one complete wire
/// frame (COBS bytes followed by the 0x00 delimiter). Returns its length.
///
/// Layout before COBS: `seq: u16 LE`, `kind: u8`, payload (fixed size per
/// kind, little-endian), `crc32c: u32 LE` over everything before it.
pub fn encode<M: Message>(msg: &M, seq: u16, out: &mut [u8]) -> Result<usize, EncodeError> {
    let mut raw = [0u8; MAX_RAW_LEN];
    let mut w = Writer::new(&mut raw);
    w.u16(seq);
    w.u8(msg.kind());
    msg.write_payload(&mut w);
    let body = w.len();
    let crc = CRC.checksum(&raw[..body]);
    raw[body..body + 4].copy_from_slice(&crc.to_le_bytes());
    let raw = &raw[..body + 4];
    let needed = cobs::max_encoded_len(raw.len()) + 1;
    let too_small = EncodeError::BufferTooSmall { needed };
    let n = cobs::encode(raw, out).ok_or(too_small)?;
    *out.get_mut(n).ok_or(too_small)? = 0;
    Ok(n + 1)
}

/// Decodes one frame's bytes (COBS, without the delimiter). Used by
/// [`Decoder`]; public for callers that split frames themselves.
pub fn decode_frame<M: Message>(cobs_bytes: &mut [u8]) -> Result<Frame<M>, DecodeError> {
    let n = cobs::decode_in_place(cobs_bytes).ok_or(DecodeError::Cobs)?;
    let raw = &cobs_bytes[..n];
    if n < 3 + 4 {
        return Err(DecodeError::TooShort);
    }
    let (body, crc) = raw.split_at(n - 4);
    let crc = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
    if CRC.checksum(body) != crc {
        return Err(DecodeError::Crc);
    }
    let seq = u16::from_le_bytes([body[0], body[1]]);
    let mut r = Reader::new(&body[3..]);
    let msg = M::read_payload(body[2], &mut r)?;
    if !r.is_empty() {
        return Err(DecodeError::BadLength);
    }
    Ok(Frame { seq, msg })
}

/// Counts kept by a [`Decoder`] (wrapping).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Frames decoded and accepted.
    pub ok: u32,
    /// Frames rejected for COBS, length, CRC, kind or value errors.
    pub corrupt: u32,
    /// Frames dropped because they were too long (runaway garbage).
    pub dropped: u32,
}

/// A streaming decoder for messages of type `M` (`HostMsg` on the bench,
/// `BenchMsg` on the host), with a fixed buffer of [`MAX_ENCODED_LEN`] bytes.
///
/// Feed it every received byte, in order. Empty frames (consecutive 0x00) are
/// ignored, so a sender may send a lone 0x00 at any time to flush a partial
/// frame from the receiver.
pub struct Decoder<M> {
    buf: [u8; MAX_ENCODED_LEN],
    len: usize,
    overflowed: bool,
    stats: DecoderStats,
    _msg: core::marker::PhantomData<fn() -> M>,
}

impl<M: Message> Default for Decoder<M> {
    fn default() -> Self {
        Self::new()
    }
}

impl<M: Message> Decoder<M> {
    pub const fn new() -> Self {
        Decoder {
            buf: [0; MAX_ENCODED_LEN],
            len: 0,
            overflowed: false,
            stats: DecoderStats {
                ok: 0,
                corrupt: 0,
                dropped: 0,
            },
            _msg: core::marker::PhantomData,
        }
    }

    /// Pushes one byte. Returns `Some` when the byte ends a (non-empty) frame:
    /// the frame, or why it was rejected.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame<M>, DecodeError>> {
        if byte != 0 {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let len = core::mem::take(&mut self.len);
        if core::mem::take(&mut self.overflowed) {
            self.stats.dropped = self.stats.dropped.wrapping_add(1);
            return Some(Err(DecodeError::Overflow));
        }
        if len == 0 {
            return None;
        }
        let result = decode_frame(&mut self.buf[..len]);
        match result {
            Ok(_) => self.stats.ok = self.stats.ok.wrapping_add(1),
            Err(_) => self.stats.corrupt = self.stats.corrupt.wrapping_add(1),
        }
        Some(result)
    }

    /// Iterates over the frames (and errors) that `bytes` completes.
    pub fn feed<'d, 'b>(&'d mut self, bytes: &'b [u8]) -> Feed<'d, 'b, M> {
        Feed {
            decoder: self,
            bytes: bytes.iter(),
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }

    /// Forgets any partial frame (e.g. after the port was reopened).
    pub fn reset(&mut self) {
        self.len = 0;
        self.overflowed = false;
    }
}

/// Iterator returned by [`Decoder::feed`].
pub struct Feed<'d, 'b, M> {
    decoder: &'d mut Decoder<M>,
    bytes: core::slice::Iter<'b, u8>,
}

impl<M: Message> Iterator for Feed<'_, '_, M> {
    type Item = Result<Frame<M>, DecodeError>;

    fn next(&mut self) -> Option<Self::Item> {
        for &b in self.bytes.by_ref() {
            if let Some(r) = self.decoder.push(b) {
                return Some(r);
            }
        }
        None
    }
}
