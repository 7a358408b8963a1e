//! Sequence-number handling: resends are acked again but run once; stale
//! frames are refused; `Hello` starts a new numbering.

use super::bench::Bench;
use paul_protocol::{BenchMsg, ChannelMode::*, HostMsg, NakReason, PROTOCOL_VERSION};

fn completions(out: &[BenchMsg]) -> usize {
    out.iter()
        .filter(|m| matches!(m, BenchMsg::Completion(_)))
        .count()
}

#[test]
fn resend_is_acked_but_not_run_twice() {
    let mut b = Bench::silent();
    let cmd = HostMsg::TimedCommand {
        channel: 0,
        mode: Inflate,
        duration_ms: 100,
    };
    b.send_seq(10, cmd);
    b.tick(100);
    b.send_seq(10, cmd);
    assert_eq!(b.mode(0), Hold);
    b.tick(150);
    let out = b.drain();
    assert_eq!(
        out.iter()
            .filter(|m| **m == BenchMsg::Ack { seq: 10 })
            .count(),
        2
    );
    assert_eq!(completions(&out), 1);
    assert_eq!(b.fill(0), 1000);
}

#[test]
fn resend_of_refused_frame_gets_the_same_nak() {
    let mut b = Bench::silent();
    let cmd = HostMsg::TimedCommand {
        channel: 11,
        mode: Inflate,
        duration_ms: 100,
    };
    b.send_seq(3, cmd);
    b.send_seq(3, cmd);
    let nak = BenchMsg::Nak {
        seq: 3,
        reason: NakReason::BadChannel,
    };
    assert_eq!(b.drain(), vec![nak, nak]);
}

#[test]
fn old_frames_are_stale() {
    let mut b = Bench::silent();
    b.send_seq(100, HostMsg::Heartbeat);
    b.send_seq(
        60,
        HostMsg::TimedCommand {
            channel: 0,
            mode: Inflate,
            duration_ms: 10,
        },
    );
    assert_eq!(b.mode(0), Exhaust);
    assert_eq!(
        b.drain()[1],
        BenchMsg::Nak {
            seq: 60,
            reason: NakReason::Stale
        }
    );
    // out of order but newer than everything seen: runs
    b.send_seq(105, HostMsg::Led { r: 9, g: 9, b: 9 });
    b.send_seq(103, HostMsg::Led { r: 1, g: 1, b: 1 });
    assert_eq!(b.c.led(), [9, 9, 9]);
}

#[test]
fn sequence_wraps_around() {
    let mut b = Bench::silent();
    b.send_seq(u16::MAX, HostMsg::Heartbeat);
    b.send_seq(0, HostMsg::Led { r: 4, g: 5, b: 6 });
    assert_eq!(b.drain()[1], BenchMsg::Ack { seq: 0 });
    assert_eq!(b.c.led(), [4, 5, 6]);
}

#[test]
fn hello_restarts_numbering() {
    let mut b = Bench::silent();
    b.send_seq(5000, HostMsg::Heartbeat);
    let hello = HostMsg::Hello {
        host: Default::default(),
        protocol: PROTOCOL_VERSION,
    };
    b.send_seq(0, hello);
    b.send_seq(1, HostMsg::Led { r: 7, g: 7, b: 7 });
    assert_eq!(b.c.led(), [7, 7, 7]);
}
