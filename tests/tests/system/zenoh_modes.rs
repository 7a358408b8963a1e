//! zenoh's command-line conventions override the rig file, as in zenoh's own
//! tools: one service runs as a router, another as a client of it, and
//! `paulctl status` reaches both through the router alone, whichever
//! started first.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

#[test]
fn services_meet_through_a_router_given_on_the_command_line() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let router = format!("tcp/127.0.0.1:{}", free_port());
    let spawn = |service: &str, args: &[&str]| {
        Guard(
            Command::new(bin(&format!("paul-{service}")))
                .arg("--config")
                .arg(&cfg)
                .args(args)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        )
    };
    // The client first: a service started before its router waits for it.
    // Until the recorder knocks, a bare listener stands where the router
    // will be; the router starts once the client is trying to reach it.
    let stand_in = TcpListener::bind(router.trim_start_matches("tcp/")).unwrap();
    stand_in.set_nonblocking(true).unwrap();
    let _recorder = spawn(
        "recorder",
        &["-m", "client", "-e", &router, "--instance", "lab-b"],
    );
    assert!(
        wait_until(Duration::from_secs(20), || stand_in.accept().is_ok()),
        "the recorder (client) never tried to reach its router at {router}"
    );
    drop(stand_in);
    let _solver = spawn(
        "solver",
        &["-m", "router", "-l", &router, "--no-multicast-scouting"],
    );

    let start = Instant::now();
    loop {
        let out = run_with_timeout(
            Command::new(bin("paulctl"))
                .args([
                    "status",
                    "--json",
                    "--wait-ms",
                    "700",
                    "-m",
                    "client",
                    "-e",
                    &router,
                ])
                .arg("--config")
                .arg(&cfg),
            Duration::from_secs(15),
        );
        // paulctl fails fast while the router is not listening yet.
        if !out.status.success() {
            assert!(start.elapsed() < Duration::from_secs(20), "{out:?}");
            std::thread::sleep(Duration::from_millis(200));
            continue;
        }
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let alive = |s: &str, i: Option<&str>| {
            v["services"].as_array().unwrap().iter().any(|e| {
                e["service"] == s && e["alive"] == true && i.is_none_or(|i| e["instance"] == i)
            })
        };
        if alive("solver", None) && alive("recorder", Some("lab-b")) {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "not both alive: {v}"
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}
