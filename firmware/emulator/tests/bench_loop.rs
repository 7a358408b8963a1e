//! The emulated bench over its real pty, from a plain host written here:
//! handshake, a timed inflation, its completion and the plant's record.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::io::{Read, Write};
use std::time::{Duration, Instant};

use paul_emulator::{BenchOptions, EmulatedBench, RecordingPlant};
use paul_protocol::{
    encode, BenchMsg, ChannelMode, Decoder, HostMsg, Outcome, Version,
    DEFAULT_HEARTBEAT_TIMEOUT_MS, MAX_ENCODED_LEN,
};

fn send(port: &mut std::fs::File, msg: HostMsg, seq: u16) {
    let mut buf = [0u8; MAX_ENCODED_LEN];
    let n = encode(&msg, seq, &mut buf).unwrap();
    port.write_all(&buf[..n]).unwrap();
}

fn read_until(
    port: &mut std::fs::File,
    dec: &mut Decoder<BenchMsg>,
    timeout: Duration,
    mut pred: impl FnMut(&BenchMsg) -> bool,
) -> Option<BenchMsg> {
    let deadline = Instant::now() + timeout;
    let mut buf = [0u8; 256];
    while Instant::now() < deadline {
        match port.read(&mut buf) {
            Ok(n) if n > 0 => {
                for f in dec.feed(&buf[..n]).flatten() {
                    if pred(&f.msg) {
                        return Some(f.msg);
                    }
                }
            }
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
    None
}

/// A heartbeat (sequence 1), then a 1000 ms inflation of channel 0 (2).
fn start_inflation(port: &mut std::fs::File) {
    send(port, HostMsg::Heartbeat, 1);
    send(
        port,
        HostMsg::TimedCommand {
            channel: 0,
            mode: ChannelMode::Inflate,
            duration_ms: 1000,
        },
        2,
    );
}

/// The port opened and locked as the gateway does (`flock`): a host that
/// holds the line.
fn open_locked(path: &std::path::Path) -> nix::fcntl::Flock<std::fs::File> {
    nix::fcntl::Flock::lock(open(path), nix::fcntl::FlockArg::LockExclusiveNonblock)
        .map_err(|(_, e)| e)
        .unwrap()
}

fn open(path: &std::path::Path) -> std::fs::File {
    use std::os::unix::fs::OpenOptionsExt;
    // Non-blocking reads.
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(nix::fcntl::OFlag::O_NONBLOCK.bits())
        .open(path)
        .unwrap()
}

#[test]
fn a_timed_inflation_runs_exactly_and_completes() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("bench");
    let bench = EmulatedBench::start(
        BenchOptions {
            link: Some(link.clone()),
            ..BenchOptions::default()
        },
        RecordingPlant::paul(),
    )
    .unwrap();
    let mut port = open(&link);
    let mut dec = Decoder::<BenchMsg>::new();
    send(
        &mut port,
        HostMsg::Hello {
            host: Version::default(),
            protocol: paul_protocol::PROTOCOL_VERSION,
        },
        1,
    );
    let hello = read_until(&mut port, &mut dec, Duration::from_secs(2), |m| {
        matches!(m, BenchMsg::HelloReply { .. })
    });
    assert!(hello.is_some(), "no HelloReply");
    let t0 = Instant::now();
    send(
        &mut port,
        HostMsg::TimedCommand {
            channel: 4,
            mode: ChannelMode::Inflate,
            duration_ms: 120,
        },
        2,
    );
    let done = read_until(&mut port, &mut dec, Duration::from_secs(2), |m| {
        matches!(m, BenchMsg::Completion(_))
    })
    .expect("a completion");
    let took = t0.elapsed();
    let BenchMsg::Completion(c) = done else {
        unreachable!()
    };
    assert_eq!(
        (c.seq, c.channel, c.actual_ms, c.outcome),
        (2, 4, 120, Outcome::Done)
    );
    println!(
        "completion after {:.1} ms of wall clock for 120 ms",
        took.as_secs_f64() * 1e3
    );
    let plant = bench.plant();
    assert_eq!(plant.inflated_ms(4), 120);
    assert!((plant.fills_ms[4] - 120.0).abs() < 1e-9);
}

#[test]
fn faster_than_real_time_and_heartbeat_loss_vents() {
    let bench = EmulatedBench::start(
        BenchOptions {
            time_scale: 10.0,
            ..BenchOptions::default()
        },
        RecordingPlant::paul(),
    )
    .unwrap();
    let mut port = open(&bench.pty_path().unwrap());
    start_inflation(&mut port);
    // No more heartbeats: the watchdog (150 simulated ms) trips long before
    // the inflation ends, about 15 ms of wall clock at 10x.
    let timeout = u64::from(DEFAULT_HEARTBEAT_TIMEOUT_MS);
    let s = bench
        .wait_for(Duration::from_secs(2), |s| s.state.latched.is_some())
        .expect("the heartbeat watchdog latches");
    assert!(s.now_ms >= timeout);
    let inflated = bench.plant().inflated_ms(0);
    assert!(
        (timeout - 1..=timeout + 1).contains(&inflated),
        "{inflated}"
    );
    assert_eq!(s.outputs.valves[0], ChannelMode::Exhaust);
}

/// At 10× a 150 ms stall of the host is 1500 simulated ms, ten times the
/// watchdog's 150: the bench waits for the late host that holds the line
/// instead of venting, the inflation keeps its exact length, and a host
/// that goes silent for good is still vented.
#[test]
fn a_host_late_by_a_stall_is_waited_for_on_a_fast_clock() {
    let bench = EmulatedBench::start(
        BenchOptions {
            time_scale: 10.0,
            ..BenchOptions::default()
        },
        RecordingPlant::paul(),
    )
    .unwrap();
    let mut port = open_locked(&bench.pty_path().unwrap());
    let mut seq = 1;
    let mut beat = |port: &mut std::fs::File| {
        seq += 1;
        send(port, HostMsg::Heartbeat, seq);
    };
    beat(&mut port);
    send(
        &mut port,
        HostMsg::TimedCommand {
            channel: 0,
            mode: ChannelMode::Inflate,
            duration_ms: 1000,
        },
        100,
    );
    let stalled = Instant::now();
    while stalled.elapsed() < Duration::from_millis(150) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        bench.snapshot().state.latched.is_none(),
        "a 150 ms stall latched the bench"
    );
    // The host is back: heartbeats until the inflation has run its course.
    let deadline = Instant::now() + Duration::from_secs(5);
    while bench.plant().inflated_ms(0) < 1000 && Instant::now() < deadline {
        beat(&mut port);
        std::thread::sleep(Duration::from_millis(5));
    }
    assert_eq!(bench.plant().inflated_ms(0), 1000);
    assert!(bench.snapshot().state.latched.is_none());

    // Gone for good: vented once the host has been quiet for longer than a stall.
    let quiet = Instant::now();
    let s = bench
        .wait_for(Duration::from_secs(5), |s| s.state.latched.is_some())
        .expect("a silent host is still vented");
    assert!(quiet.elapsed() >= paul_emulator::HOST_STALL_WALL);
    assert!(
        s.outputs.modes().iter().all(|&m| m == ChannelMode::Exhaust),
        "{:?}",
        s.outputs
    );
}

/// At real time: a host that holds the line but stalls for 400 ms, well
/// past the 150 ms watchdog, is waited for (the stall is the machine's,
/// not the host's death); the same host letting go of the line (as a
/// killed gateway does) is vented one timeout after its last frame.
#[test]
fn a_late_host_is_waited_for_at_real_time_until_it_lets_go_of_the_line() {
    let bench = EmulatedBench::start(BenchOptions::default(), RecordingPlant::paul()).unwrap();
    let mut port = open_locked(&bench.pty_path().unwrap());
    start_inflation(&mut port);
    let stalled = Instant::now();
    while stalled.elapsed() < Duration::from_millis(400) {
        std::thread::sleep(Duration::from_millis(5));
    }
    assert!(
        bench.snapshot().state.latched.is_none(),
        "a 400 ms stall of a host holding the line latched the bench"
    );
    send(&mut port, HostMsg::Heartbeat, 3);
    let last = bench
        .wait_for(Duration::from_secs(1), |s| s.line.rx_bytes > 0)
        .unwrap();
    drop(port);
    let gone = Instant::now();
    let s = bench
        .wait_for(Duration::from_secs(2), |s| s.state.latched.is_some())
        .expect("a host that let go of the line is vented");
    let timeout = u64::from(DEFAULT_HEARTBEAT_TIMEOUT_MS);
    println!(
        "vented {:.0} ms after the host let go ({} simulated ms after the bench last looked)",
        gone.elapsed().as_secs_f64() * 1e3,
        s.now_ms - last.now_ms
    );
    assert!(
        gone.elapsed() < Duration::from_millis(timeout + 200),
        "vented {:?} after the host let go",
        gone.elapsed()
    );
    assert_eq!(s.outputs.valves[0], ChannelMode::Exhaust);
}
