//! `paulctl up` with the simulated rig's config: every service comes alive,
//! the beacon is lit at the rig file's brightness and seen (a valid pose,
//! with no move asked), `paulctl status --json` lists the services, a
//! service SIGKILLed is started again, and SIGTERM stops them all cleanly.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

#[test]
fn paulctl_up_brings_the_rig_up_and_down() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    // A brightness of the rig file's own, not the default.
    let text = std::fs::read_to_string(&cfg).unwrap();
    assert!(text.contains("led_rgb = [255, 255, 255]"), "{text}");
    std::fs::write(
        &cfg,
        text.replace("led_rgb = [255, 255, 255]", "led_rgb = [230, 210, 190]"),
    )
    .unwrap();
    let expected = paul_ctl::up::launch_list(&paul_common::RigConfig::load(&cfg).unwrap()).unwrap();
    assert_eq!(
        expected,
        paul_ctl::up::SERVICES,
        "the sim rig launches every service"
    );

    let log = std::fs::File::create(dir.path().join("up.log")).unwrap();
    let up = Command::new(bin("paulctl"))
        .arg("up")
        .arg("--config")
        .arg(&cfg)
        .stdout(Stdio::from(log.try_clone().unwrap()))
        .stderr(Stdio::from(log))
        .spawn()
        .unwrap();
    let mut up = Guard(up);
    let pid = up.0.id();

    // Every service alive within 20 s, seen by a separate `paulctl status`.
    let started = Instant::now();
    let status = loop {
        let out = run_with_timeout(
            Command::new(bin("paulctl"))
                .args(["status", "--json", "--wait-ms", "700", "--config"])
                .arg(&cfg),
            Duration::from_secs(15),
        );
        assert!(out.status.success(), "status failed: {out:?}");
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let alive: Vec<String> = v["services"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|e| e["alive"] == true)
            .map(|e| e["service"].as_str().unwrap().to_string())
            .collect();
        if expected.iter().all(|s| alive.contains(s)) {
            break v;
        }
        if let Ok(Some(s)) = up.0.try_wait() {
            panic!(
                "paulctl up exited early ({s}):\n{}",
                std::fs::read_to_string(dir.path().join("up.log")).unwrap()
            );
        }
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "not every service alive within 20 s: {v}\n{}",
            std::fs::read_to_string(dir.path().join("up.log")).unwrap()
        );
        std::thread::sleep(Duration::from_millis(200));
    };
    println!(
        "all {} services alive after {:.1} s",
        expected.len(),
        started.elapsed().as_secs_f64()
    );
    for e in status["services"].as_array().unwrap() {
        assert!(e["instance"].is_string(), "instance listed: {e}");
    }

    // Nobody asked for a move: the beacon is lit at the rig file's
    // brightness and the cameras see it (a valid pose, as Foxglove shows).
    let lit = wait_until(Duration::from_secs(20), || {
        let out = run_with_timeout(
            Command::new(bin("paulctl"))
                .args(["sim", "truth", "--config"])
                .arg(&cfg),
            Duration::from_secs(10),
        );
        let truth: Option<paul_common::msg::SimTruth> = serde_json::from_slice(&out.stdout).ok();
        truth.is_some_and(|t| t.led_rgb == [230, 210, 190])
    });
    assert!(lit, "the beacon not lit at beacon.led_rgb within 20 s");
    let poses = beacon_poses(&cfg, Duration::from_secs(30), |p| {
        p.last().is_some_and(|p| p.valid)
    });
    assert!(
        poses.last().is_some_and(|p| p.valid),
        "no valid pose within 30 s of the rig up; last {:?}",
        poses.last()
    );
    println!("the beacon lit at beacon.led_rgb and seen: a valid pose with no move asked");

    let children = children_of(pid);
    assert!(
        children.len() >= expected.len(),
        "paulctl has {} children",
        children.len()
    );

    // The gateway SIGKILLed: paulctl starts it again, says so, and it comes
    // back alive (as `Restart=on-failure` does under systemd).
    let is_valves = |p: &u32| {
        std::fs::read_to_string(format!("/proc/{p}/cmdline"))
            .is_ok_and(|c| c.split('\0').next().unwrap_or("").ends_with("paul-valves"))
    };
    let valves = *children.iter().find(|p| is_valves(p)).unwrap();
    let killed = Instant::now();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(valves as i32),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let restarted = wait_until(Duration::from_secs(10), || {
        children_of(pid)
            .iter()
            .any(|p| *p != valves && is_valves(p))
    });
    let log = std::fs::read_to_string(dir.path().join("up.log")).unwrap();
    assert!(restarted, "paul-valves not started again:\n{log}");
    assert!(
        log.contains("service valves died (killed by signal 9); starting it again"),
        "{log}"
    );
    let back = wait_until(Duration::from_secs(15), || {
        let out = run_with_timeout(
            Command::new(bin("paulctl"))
                .args(["status", "--json", "--wait-ms", "700", "--config"])
                .arg(&cfg),
            Duration::from_secs(15),
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_default();
        v["services"].as_array().is_some_and(|a| {
            a.iter()
                .any(|e| e["service"] == "valves" && e["alive"] == true)
        })
    });
    assert!(back, "valves not alive again after its restart");
    println!(
        "the gateway, SIGKILLed, alive again after {:.1} s",
        killed.elapsed().as_secs_f64()
    );
    let children = children_of(pid);

    // SIGTERM → every child gone within 5 s, exit status 0, no orphan.
    let t0 = Instant::now();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let exit =
        wait_timeout(&mut up.0, Duration::from_secs(8)).expect("paulctl exits after SIGTERM");
    let took = t0.elapsed();
    let log = std::fs::read_to_string(dir.path().join("up.log")).unwrap();
    assert!(exit.success(), "paulctl exit status {exit}:\n{log}");
    assert!(
        took < Duration::from_secs(5),
        "took {took:?} to stop:\n{log}"
    );
    let left: Vec<u32> = children.into_iter().filter(|p| is_running(*p)).collect();
    assert!(left.is_empty(), "orphans left: {left:?}");
    println!("stopped in {:.2} s", took.as_secs_f64());
    for s in &expected {
        // One camera process per `[[cameras]]` entry: `camera:cam0 |`.
        assert!(
            log.contains(&format!("{s} |")) || log.contains(&format!("{s}:cam0 |")),
            "log lines of {s} are prefixed:\n{log}"
        );
    }
}

#[test]
fn paulctl_up_names_a_service_that_dies() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = sim_config(dir.path());
    // A bin dir where paul-solver exits at once with an error.
    let bins = dir.path().join("bin");
    std::fs::create_dir(&bins).unwrap();
    for s in ["camera", "triangulator", "recorder"] {
        std::os::unix::fs::symlink(bin(&format!("paul-{s}")), bins.join(format!("paul-{s}")))
            .unwrap();
    }
    let solver = bins.join("paul-solver");
    std::fs::write(
        &solver,
        "#!/bin/sh\necho 'solver: cannot load datasets' >&2\nexit 1\n",
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&solver, std::fs::Permissions::from_mode(0o755)).unwrap();
    let text: String = std::fs::read_to_string(&cfg)
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with("services = [") {
                "services = [\"camera\", \"triangulator\", \"recorder\", \"solver\"]\n".to_string()
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    assert!(text.contains("services = [\"camera\", \"triangulator\", \"recorder\", \"solver\"]"));
    std::fs::write(&cfg, text).unwrap();
    let out = run_with_timeout(
        Command::new(bin("paulctl"))
            .arg("up")
            .arg("--config")
            .arg(&cfg)
            .arg("--bin-dir")
            .arg(&bins),
        Duration::from_secs(30),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("service solver died"), "{stderr}");
}
