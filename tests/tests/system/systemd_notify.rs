//! A service started the way systemd starts a `Type=notify` unit tells it
//! READY=1 once it has joined the rig, pings WATCHDOG=1 at half the interval
//! `WATCHDOG_USEC` gives, and STOPPING=1 on SIGTERM.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

#[test]
fn ready_watchdog_and_stopping_reach_the_notify_socket() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();

    let child = Command::new(bin("paul-solver"))
        .arg("--config")
        .arg(&cfg)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let pid = child.id();
    let mut child = Guard(child);
    // sd_notify checks WATCHDOG_PID when set; unset means "this process".

    let mut got = Vec::new();
    let start = Instant::now();
    let mut buf = [0u8; 512];
    while start.elapsed() < Duration::from_secs(15) {
        if let Ok(n) = sock.recv(&mut buf) {
            got.push((
                start.elapsed(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
        let pings = got.iter().filter(|(_, m)| m.contains("WATCHDOG=1")).count();
        if got.iter().any(|(_, m)| m.contains("READY=1")) && pings >= 3 {
            break;
        }
    }
    assert!(
        got.iter().any(|(_, m)| m.contains("READY=1")),
        "READY=1: {got:?}"
    );
    let pings: Vec<Duration> = got
        .iter()
        .filter(|(_, m)| m.contains("WATCHDOG=1"))
        .map(|(t, _)| *t)
        .collect();
    assert!(pings.len() >= 3, "watchdog pings: {got:?}");
    let gap = pings[2] - pings[1];
    assert!(
        gap >= Duration::from_millis(100) && gap <= Duration::from_millis(400),
        "pings every ~200 ms (half of 400 ms), got {gap:?}"
    );

    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let status = wait_timeout(&mut child.0, Duration::from_secs(5)).expect("stops on SIGTERM");
    assert!(status.success(), "{status}");
    let mut stopping = false;
    while let Ok(n) = sock.recv(&mut buf) {
        stopping |= String::from_utf8_lossy(&buf[..n]).contains("STOPPING=1");
    }
    assert!(stopping, "STOPPING=1 after SIGTERM");
}
