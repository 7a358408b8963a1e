//! The shipped systemd units pass `systemd-analyze verify` (with ExecStart
//! pointed at the built binaries), and the gateway's unit keeps its device.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::Command;
use std::time::Duration;

use paul_integration::*;

#[test]
fn systemd_units_verify() {
    let Ok(which) = Command::new("sh")
        .args(["-c", "command -v systemd-analyze"])
        .output()
    else {
        panic!("cannot run sh");
    };
    assert!(
        which.status.success(),
        "systemd-analyze is not installed: run scripts/setup.sh (it installs the `systemd` package)"
    );
    let zenohd = paul_ctl::up::find_zenohd(&bin_dir())
        .expect("zenohd is not installed: run scripts/setup.sh");
    let dir = tempfile::tempdir().unwrap();
    let units = root().join("deploy/systemd");
    let mut files = Vec::new();
    for entry in std::fs::read_dir(&units).unwrap() {
        let p = entry.unwrap().path();
        let text = std::fs::read_to_string(&p)
            .unwrap()
            .replace("/usr/local/bin/zenohd", &zenohd.display().to_string())
            .replace("/usr/local/bin/", &format!("{}/", bin_dir().display()));
        let dest = dir.path().join(p.file_name().unwrap());
        std::fs::write(&dest, text).unwrap();
        files.push(dest);
    }
    assert!(files.len() >= 7, "a unit per service plus paul.target");
    let out = run_with_timeout(
        Command::new("systemd-analyze").arg("verify").args(&files),
        Duration::from_secs(60),
    );
    assert!(
        out.status.success(),
        "systemd-analyze verify:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let valves = std::fs::read_to_string(units.join("paul-valves.service")).unwrap();
    assert!(
        !valves.contains("PrivateDevices=yes"),
        "the gateway needs its serial device"
    );
    assert!(valves.contains("DeviceAllow=char-ttyACM rw"));
    // Each service signs in as its own user, with a credential only it reads.
    for s in paul_ctl::up::SERVICES {
        let unit = std::fs::read_to_string(units.join(format!("paul-{s}.service"))).unwrap();
        assert!(
            unit.contains(&format!(
                "LoadCredential=zenoh:/etc/paul/zenoh/{s}@paul.cred"
            )),
            "paul-{s}.service loads its own zenoh credential"
        );
    }
    let router = std::fs::read_to_string(units.join("paul-router.service")).unwrap();
    assert!(router.contains("zenohd -c /etc/paul/zenoh/router.json5"));
    for s in paul_ctl::up::SERVICES {
        bin(&format!("paul-{s}"));
        assert!(
            units.join(format!("paul-{s}.service")).exists(),
            "unit for {s}"
        );
    }
}
