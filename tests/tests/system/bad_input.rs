//! Bad start-up input to a service: a one-line error naming the problem, exit
//! status 2, no panic, no backtrace.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::Command;
use std::time::Duration;

use paul_integration::*;

fn check_usage_error(out: std::process::Output, must_name: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "exit status 2: {stderr}");
    assert!(stderr.contains(must_name), "names {must_name:?}: {stderr}");
    assert!(
        !stderr.contains("panicked") && !stderr.contains("backtrace"),
        "{stderr}"
    );
    let error_lines: Vec<&str> = stderr.lines().filter(|l| l.contains("error")).collect();
    assert_eq!(error_lines.len(), 1, "one error line: {stderr}");
}

#[test]
fn missing_config_file() {
    let out = run_with_timeout(
        Command::new(bin("paul-solver")).args(["--config", "/nonexistent/rig.toml"]),
        Duration::from_secs(10),
    );
    check_usage_error(out, "/nonexistent/rig.toml");
}

#[test]
fn malformed_unknown_key_and_out_of_range() {
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read_to_string(sim_config(dir.path())).unwrap();
    let cases = [
        (good.replace("[rig]", "[rig"), "rig.toml"),
        (good.replace("[arm]", "[arm]\ncolour = \"blue\""), "colour"),
        (
            good.replace("budget_ms = 1000.0", "budget_ms = 2000.0"),
            "safety.budget_ms",
        ),
        (
            good.replace("baud = 115200", "baud = 1200"),
            "baud = 1200 | ^^^^ 1200 baud is refused",
        ),
    ];
    for (text, name) in cases {
        let p = dir.path().join("rig.toml");
        std::fs::write(&p, text).unwrap();
        for binary in ["paul-triangulator", "paulctl"] {
            let mut cmd = Command::new(bin(binary));
            if binary == "paulctl" {
                cmd.arg("status");
            }
            let out = run_with_timeout(cmd.arg("--config").arg(&p), Duration::from_secs(10));
            check_usage_error(out, name);
        }
    }
}

#[test]
fn zenoh_port_already_in_use() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    let held = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = held.local_addr().unwrap().port();
    let out = run_with_timeout(
        Command::new(bin("paul-recorder"))
            .arg("--config")
            .arg(&cfg)
            .arg("--listen")
            .arg(format!("tcp/127.0.0.1:{port}")),
        Duration::from_secs(10),
    );
    check_usage_error(out, &port.to_string());
}
