//! Codec tests: round trips, decoder robustness and resynchronisation,
//! single-bit error rejection, sizes, and the limits check.

mod strategies;

use crate::*;
use proptest::prelude::*;
use strategies::{bench_msg, host_msg};

fn enc<M: Message>(msg: &M, seq: u16) -> Vec<u8> {
    let mut buf = [0u8; MAX_ENCODED_LEN];
    let n = encode(msg, seq, &mut buf).unwrap();
    buf[..n].to_vec()
}

fn decode_all<M: Message>(bytes: &[u8]) -> Vec<Result<Frame<M>, DecodeError>> {
    Decoder::<M>::new().feed(bytes).collect()
}

/// Every single-bit flip of `wire` (delimiter included), followed by a
/// delimiter to flush it, yields no accepted frame at all.
fn assert_bit_flips_rejected<M: Message + core::fmt::Debug>(wire: &[u8]) {
    for i in 0..wire.len() * 8 {
        let mut bad = wire.to_vec();
        bad[i / 8] ^= 1 << (i % 8);
        bad.push(0);
        let accepted: Vec<_> = decode_all::<M>(&bad)
            .into_iter()
            .filter_map(Result::ok)
            .collect();
        assert!(
            accepted.is_empty(),
            "bit {i} flipped, yet accepted {accepted:?}"
        );
    }
}

#[test]
fn largest_messages_fit() {
    let state = BenchMsg::State(State::default());
    let hello = BenchMsg::HelloReply {
        firmware: Version::default(),
        protocol: PROTOCOL_VERSION,
        channels: 12,
        limits: Limits::default(),
    };
    for m in [state, hello] {
        let mut raw = [0u8; MAX_PAYLOAD_LEN];
        let mut w = Writer::new(&mut raw);
        m.write_payload(&mut w);
        assert!(w.len() <= MAX_PAYLOAD_LEN);
    }
    let set = HostMsg::SetLimits(Limits::default());
    assert!(enc(&set, 0).len() <= MAX_ENCODED_LEN);
}

#[test]
fn known_encoding() {
    // seq 0x0102, Ack{seq: 0x0300}: raw 02 01 82 00 03 + CRC-32C LE
    let wire = enc(&BenchMsg::Ack { seq: 0x0300 }, 0x0102);
    let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI).checksum(&[2, 1, 0x82, 0, 3]);
    let mut raw = vec![2, 1, 0x82, 0, 3];
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut expect = vec![0u8; 16];
    let n = cobs::encode(&raw, &mut expect).unwrap();
    expect.truncate(n);
    expect.push(0);
    assert_eq!(wire, expect);
    assert_eq!(wire.iter().filter(|&&b| b == 0).count(), 1);
}

#[test]
fn small_buffer_is_an_error() {
    let mut buf = [0u8; 8];
    let r = encode(&HostMsg::SetLimits(Limits::default()), 1, &mut buf);
    assert!(matches!(r, Err(EncodeError::BufferTooSmall { needed }) if needed <= MAX_ENCODED_LEN));
}

#[test]
fn direction_is_checked() {
    let wire = enc(&HostMsg::Heartbeat, 5);
    assert_eq!(
        decode_all::<BenchMsg>(&wire),
        vec![Err(DecodeError::UnknownKind(0x02))]
    );
}

#[test]
fn resyncs_after_garbage_and_counts() {
    let good = enc(&HostMsg::Rearm, 9);
    let mut stream = vec![0x55, 0x13, 0x00]; // short garbage frame: corrupt
    stream.extend(std::iter::repeat_n(0xAA, 500)); // runaway garbage: dropped
    stream.push(0);
    stream.extend_from_slice(&good);
    stream.extend_from_slice(&[0, 0, 0]); // empty frames are ignored
    stream.extend_from_slice(&good[..4]); // truncated by a line glitch...
    stream.push(0);
    stream.extend_from_slice(&good); // ...then fine again
    let mut dec = Decoder::<HostMsg>::new();
    let out: Vec<_> = dec.feed(&stream).collect();
    let ok = Frame {
        seq: 9,
        msg: HostMsg::Rearm,
    };
    assert_eq!(out.len(), 5);
    assert!(out[0].is_err());
    assert_eq!(out[1], Err(DecodeError::Overflow));
    assert_eq!(out[2], Ok(ok));
    assert!(out[3].is_err());
    assert_eq!(out[4], Ok(ok));
    assert_eq!(
        dec.stats(),
        DecoderStats {
            ok: 2,
            corrupt: 2,
            dropped: 1
        }
    );
}

#[test]
fn trailing_payload_byte_is_rejected() {
    // A valid CRC over a payload one byte too long must still be refused.
    let mut raw = vec![1, 0, 0x02, 0x77];
    let crc = CRC.checksum(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut cobs_bytes = vec![0u8; 16];
    let n = cobs::encode(&raw, &mut cobs_bytes).unwrap();
    assert_eq!(
        decode_frame::<HostMsg>(&mut cobs_bytes[..n]),
        Err(DecodeError::BadLength)
    );
}

#[test]
fn fill_together_flag_is_one_byte_and_only_0_or_1() {
    let together = Limits {
        fill_together: true,
        ..Limits::default()
    };
    let set = HostMsg::SetLimits(together);
    let wire = enc(&set, 3);
    assert_eq!(
        decode_all::<HostMsg>(&wire),
        vec![Ok(Frame { seq: 3, msg: set })]
    );
    // The flag is the payload's last byte: 2 is out of range, the frame refused.
    let mut raw = vec![3, 0, 0x08];
    let mut payload = [0u8; MAX_PAYLOAD_LEN];
    let mut w = Writer::new(&mut payload);
    host::write_limits(&mut w, &together);
    let n = w.len();
    payload[n - 1] = 2;
    raw.extend_from_slice(&payload[..n]);
    let crc = CRC.checksum(&raw);
    raw.extend_from_slice(&crc.to_le_bytes());
    let mut cobs_bytes = vec![0u8; MAX_ENCODED_LEN];
    let m = cobs::encode(&raw, &mut cobs_bytes).unwrap();
    assert_eq!(
        decode_frame::<HostMsg>(&mut cobs_bytes[..m]),
        Err(DecodeError::BadValue)
    );
}

#[test]
fn limits_validation() {
    assert_eq!(Limits::default().validate(), Ok(()));
    assert_eq!(Limits::uniform(HARD_BUDGET_CAP_MS).validate(), Ok(()));
    let mut l = Limits::default();
    l.budget_ms[7] = HARD_BUDGET_CAP_MS + 1;
    assert_eq!(
        l.validate(),
        Err(LimitsError::BudgetAboveCap { channel: 7 })
    );
    let l = Limits {
        heartbeat_timeout_ms: MAX_HEARTBEAT_TIMEOUT_MS + 1,
        ..Limits::default()
    };
    assert_eq!(l.validate(), Err(LimitsError::HeartbeatTimeout));
    let l = Limits {
        deflation_milli: MIN_DEFLATION_MILLI - 1,
        ..Limits::default()
    };
    assert_eq!(l.validate(), Err(LimitsError::DeflationFactor));
}

#[test]
fn fill_units() {
    assert_eq!(Fill(10_000).ms_ceil(), 1000);
    assert_eq!(Fill(10_001).ms_ceil(), 1001);
    assert_eq!(Fill(15).as_ms_f32(), 1.5);
}

proptest! {
    #[test]
    fn host_messages_round_trip(msg in host_msg(), seq in any::<u16>()) {
        let wire = enc(&msg, seq);
        prop_assert_eq!(wire.iter().position(|&b| b == 0), Some(wire.len() - 1));
        prop_assert_eq!(decode_all::<HostMsg>(&wire), vec![Ok(Frame { seq, msg })]);
    }

    #[test]
    fn bench_messages_round_trip(msg in bench_msg(), seq in any::<u16>()) {
        let wire = enc(&msg, seq);
        prop_assert_eq!(decode_all::<BenchMsg>(&wire), vec![Ok(Frame { seq, msg })]);
    }

    #[test]
    fn back_to_back_frames(msgs in proptest::collection::vec(bench_msg(), 1..20)) {
        let mut stream = Vec::new();
        for (i, m) in msgs.iter().enumerate() {
            stream.extend(enc(m, i as u16));
        }
        let got: Vec<_> = decode_all::<BenchMsg>(&stream).into_iter().map(|r| r.unwrap().msg).collect();
        prop_assert_eq!(got, msgs);
    }

    #[test]
    fn no_byte_stream_panics(bytes in proptest::collection::vec(any::<u8>(), 0..2000)) {
        let mut h = Decoder::<HostMsg>::new();
        let nh = h.feed(&bytes).count();
        let s = h.stats();
        prop_assert_eq!(nh, (s.ok + s.corrupt + s.dropped) as usize);
        let mut b = Decoder::<BenchMsg>::new();
        let nb = b.feed(&bytes).count();
        let s = b.stats();
        prop_assert_eq!(nb, (s.ok + s.corrupt + s.dropped) as usize);
    }

    #[test]
    fn garbage_then_frame_is_recovered(
        garbage in proptest::collection::vec(any::<u8>(), 0..300),
        msg in host_msg(),
    ) {
        let mut stream = garbage;
        stream.push(0);
        stream.extend(enc(&msg, 42));
        let out = decode_all::<HostMsg>(&stream);
        prop_assert_eq!(out.last(), Some(&Ok(Frame { seq: 42, msg })));
    }

    #[test]
    fn single_bit_errors_rejected_host(msg in host_msg(), seq in any::<u16>()) {
        assert_bit_flips_rejected::<HostMsg>(&enc(&msg, seq));
    }

    #[test]
    fn single_bit_errors_rejected_bench(msg in bench_msg(), seq in any::<u16>()) {
        assert_bit_flips_rejected::<BenchMsg>(&enc(&msg, seq));
    }
}

/// The payload sizes documented in the crate's table.
#[test]
fn payload_sizes_match_the_documented_table() {
    fn payload_len<M: Message>(m: &M) -> usize {
        let mut wire = enc(m, 0);
        wire.pop();
        cobs::decode_in_place(&mut wire).unwrap() - 3 - 4
    }
    let limits = Limits::default();
    let host = [
        (
            HostMsg::Hello {
                host: Version::default(),
                protocol: 1,
            },
            5,
        ),
        (HostMsg::Heartbeat, 0),
        (
            HostMsg::TimedCommand {
                channel: 0,
                mode: ChannelMode::Hold,
                duration_ms: 1,
            },
            4,
        ),
        (HostMsg::VentAll, 0),
        (HostMsg::Led { r: 0, g: 0, b: 0 }, 3),
        (HostMsg::SetLimits(limits), 29),
        (HostMsg::RequestState, 0),
    ];
    for (m, n) in host {
        assert_eq!(payload_len(&m), n, "{m:?}");
    }
    let completion = Completion {
        seq: 0,
        channel: 0,
        mode: ChannelMode::Hold,
        requested_ms: 0,
        actual_ms: 0,
        fill: Fill(0),
        outcome: Outcome::Done,
    };
    let bench = [
        (
            BenchMsg::HelloReply {
                firmware: Version::default(),
                protocol: 1,
                channels: 9,
                limits,
            },
            35,
        ),
        (BenchMsg::Ack { seq: 0 }, 2),
        (
            BenchMsg::Nak {
                seq: 0,
                reason: NakReason::Stale,
            },
            3,
        ),
        (BenchMsg::Completion(completion), 12),
        (BenchMsg::State(State::default()), 55),
        (
            BenchMsg::Fault {
                code: FaultCode::EStopInput,
                channel: None,
            },
            2,
        ),
    ];
    for (m, n) in bench {
        assert_eq!(payload_len(&m), n, "{m:?}");
    }
}

#[test]
fn the_erase_baud_cannot_be_made() {
    use crate::{Baud, BaudError};
    assert_eq!(Baud::new(1200), Err(BaudError::Erase));
    assert_eq!("1200".parse::<Baud>(), Err(BaudError::Erase));
    assert_eq!(Baud::new(115_200).map(Baud::get), Ok(115_200));
    assert!(Baud::new(0).is_err());
    assert_eq!("fast".parse::<Baud>(), Err(BaudError::NotANumber));
}
