//! Helpers for the multi-process tests in `tests/tests/`: where the built
//! binaries are, free loopback ports, a rig config of the simulated rig on
//! those ports (or as clients of a router), child processes that are killed
//! when a test ends, and network namespaces as test hosts ([`netns`]).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

pub mod netns;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

pub use paul_testkit::{free_port, wait_for, wait_until, wait_until_async, POLL};

/// The folder of the workspace's built binaries (`target/debug`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    // target/debug/deps/<test> → target/debug
    exe.parent()
        .and_then(Path::parent)
        .expect("target dir")
        .to_path_buf()
}

/// The path of a built binary; panics with the fix when it is missing.
pub fn bin(name: &str) -> PathBuf {
    let p = bin_dir().join(name);
    assert!(
        p.exists(),
        "{} is not built: run `cargo build --workspace --bins` first (with `--release` for `cargo bench`)",
        p.display()
    );
    p
}

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

/// Writes `deploy/sim.toml` into `dir` with every zenoh port (and the
/// viewer's WebSocket port) replaced by a free one and every path moved into
/// `dir`; returns the file.
pub fn sim_config(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(root().join("deploy/sim.toml")).unwrap();
    let mut out = String::new();
    let mut section = String::new();
    for line in text.lines() {
        if line.starts_with('[') {
            section = line.trim().to_string();
        }
        let line = if line.starts_with("port = ") && section == "[viz]" {
            // The Foxglove server's port: a free one too.
            format!("port = {}", free_port())
        } else if let Some(idx) = line.find("tcp/127.0.0.1:") {
            let end = line[idx..].find('"').map(|e| idx + e).unwrap_or(line.len());
            format!(
                "{}tcp/127.0.0.1:{}{}",
                &line[..idx],
                free_port(),
                &line[end..]
            )
        } else if line.starts_with("port = ") {
            format!("port = {:?}", dir.join("bench").display().to_string())
        } else if line.starts_with("dir = ") {
            format!("dir = {:?}", dir.join("recordings").display().to_string())
        } else if line.starts_with("file = ") || line.starts_with("datasets = ") {
            // Files the rig file names relative to deploy/: made absolute.
            shipped_paths_absolute(line)
        } else {
            line.to_string()
        };
        out.push_str(&line);
        out.push('\n');
    }
    let p = dir.join("rig.toml");
    std::fs::write(&p, out).unwrap();
    p
}

/// [`sim_config`] with the rig's clock at `scale` times real time.
pub fn scaled_config(dir: &Path, scale: f64) -> PathBuf {
    let cfg = sim_config(dir);
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("time_scale = 1.0", &format!("time_scale = {scale:.1}"));
    std::fs::write(&cfg, text).unwrap();
    cfg
}

/// `paulctl ARGS --config CFG`, killed after `limit`.
pub fn paulctl(cfg: &Path, args: &[&str], limit: Duration) -> Output {
    run_with_timeout(
        Command::new(bin("paulctl"))
            .args(args)
            .arg("--config")
            .arg(cfg),
        limit,
    )
}

/// [`sim_config`] with every service a client of the zenoh router at
/// `endpoint`, listening nowhere, starting from the zenoh config file
/// `zenoh_file` when given (TLS settings).
pub fn client_config(dir: &Path, endpoint: &str, zenoh_file: Option<&Path>) -> PathBuf {
    let cfg = sim_config(dir);
    let mut out = String::new();
    let mut in_listen = false;
    for line in std::fs::read_to_string(&cfg).unwrap().lines() {
        if line.starts_with('[') {
            in_listen = line.trim() == "[zenoh.listen]";
        } else if in_listen {
            continue; // a client listens nowhere
        }
        if line.starts_with("mode = \"peer\"") {
            out.push_str("mode = \"client\"\n");
        } else if line.starts_with("connect = []") {
            out.push_str(&format!("connect = [\"{endpoint}\"]\n"));
            if let Some(f) = zenoh_file {
                out.push_str(&format!("config_file = {:?}\n", f.display().to_string()));
            }
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    std::fs::write(&cfg, out).unwrap();
    cfg
}

/// A command's status, stdout and stderr, for an assertion's message.
pub fn output_text(o: &Output) -> String {
    format!(
        "{:?}\nstdout: {}\nstderr: {}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// `key = "a"` or `key = ["a", "b"]` with each relative path resolved
/// against deploy/ (where the shipped rig file lives); a comment is dropped.
fn shipped_paths_absolute(line: &str) -> String {
    let deploy = root().join("deploy");
    let (key, value) = line.split_once(" = ").unwrap();
    let value = value.split('#').next().unwrap();
    let paths: Vec<String> = value
        .split('"')
        .skip(1)
        .step_by(2)
        .map(|p| format!("{:?}", deploy.join(p).display().to_string()))
        .collect();
    if value.trim_start().starts_with('[') {
        format!("{key} = [{}]", paths.join(", "))
    } else {
        format!("{key} = {}", paths.join(""))
    }
}

/// Starts `args[0]` (a built binary of the workspace) with the rig file
/// `cfg` and the other `args`, its stdout and stderr into `log`.
pub fn spawn_service(cfg: &Path, args: &[&str], log: &Path) -> Guard {
    let log = std::fs::File::create(log).unwrap();
    Guard(
        Command::new(bin(args[0]))
            .arg("--config")
            .arg(cfg)
            .args(&args[1..])
            .stdout(std::process::Stdio::from(log.try_clone().unwrap()))
            .stderr(std::process::Stdio::from(log))
            .spawn()
            .unwrap(),
    )
}

/// The beacon poses of the rig `cfg` (`<ns>/beacon/pose`) in their order of
/// arrival, until `done` holds for those so far or `within` passes.
pub fn beacon_poses(
    cfg: &Path,
    within: Duration,
    mut done: impl FnMut(&[paul_common::msg::BeaconPose]) -> bool,
) -> Vec<paul_common::msg::BeaconPose> {
    let loaded = paul_common::RigConfig::load(cfg).unwrap();
    let keys = paul_common::Keys::new(loaded.rig.rig.namespace.clone());
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let session = paul_common::session::open(
            &loaded,
            paul_common::session::Participant::Tool,
            &paul_common::session::ZenohArgs::default(),
        )
        .await
        .unwrap();
        let sub = session
            .declare_subscriber(keys.beacon_pose())
            .await
            .unwrap();
        let deadline = tokio::time::Instant::now() + within;
        let mut out = Vec::new();
        while !done(&out) {
            let Ok(Ok(s)) = tokio::time::timeout_at(deadline, sub.recv_async()).await else {
                break;
            };
            out.push(serde_json::from_slice(&s.payload().to_bytes()).unwrap());
        }
        out
    })
}

/// Starts `paul-camera` for `cam0` and for `cam1` (the simulated rig's two
/// cameras) on the rig file `cfg`, logging to `<dir>/cam0.log` and
/// `<dir>/cam1.log`.
pub fn spawn_cameras(cfg: &Path, dir: &Path) -> [Guard; 2] {
    ["cam0", "cam1"].map(|cam| {
        spawn_service(
            cfg,
            &["paul-camera", "--camera", cam],
            &dir.join(format!("{cam}.log")),
        )
    })
}

/// Starts `paul-<service>` on the rig file `cfg`, its output appended to
/// `<dir>/<service>.log` (a service started again adds to its log).
pub fn start_service(cfg: &Path, service: &str, dir: &Path) -> Guard {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join(format!("{service}.log")))
        .unwrap();
    Guard(
        Command::new(bin(&format!("paul-{service}")))
            .arg("--config")
            .arg(cfg)
            .stdout(std::process::Stdio::from(log.try_clone().unwrap()))
            .stderr(std::process::Stdio::from(log))
            .spawn()
            .unwrap(),
    )
}

/// The last 30 lines of each `<dir>/<service>.log`, for an assertion's message.
pub fn service_logs(dir: &Path, services: &[&str]) -> String {
    services
        .iter()
        .map(|s| {
            let text = std::fs::read_to_string(dir.join(format!("{s}.log"))).unwrap_or_default();
            let tail: Vec<&str> = text.lines().rev().take(30).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            format!("--- {s}:\n{}\n", tail.join("\n"))
        })
        .collect()
}

/// CPU seconds (user + system) a process has used, from /proc/<pid>/stat.
pub fn cpu_seconds(pid: u32) -> f64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let rest = &stat[stat.rfind(')').unwrap() + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>().unwrap() + f[12].parse::<f64>().unwrap();
    let per_s = nix::unistd::sysconf(nix::unistd::SysconfVar::CLK_TCK)
        .unwrap()
        .unwrap();
    ticks / per_s as f64
}

/// A child process killed (SIGKILL) and reaped when dropped.
pub struct Guard(pub Child);

impl Drop for Guard {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Runs a command to completion with a time limit.
pub fn run_with_timeout(cmd: &mut Command, limit: Duration) -> Output {
    let child = cmd
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(limit) {
        Ok(out) => out.expect("wait"),
        Err(_) => {
            let _ = nix::sys::signal::kill(
                nix::unistd::Pid::from_raw(pid as i32),
                nix::sys::signal::Signal::SIGKILL,
            );
            panic!("{cmd:?} did not finish within {limit:?}");
        }
    }
}

/// Waits for `child` to exit, up to `limit`.
pub fn wait_timeout(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if let Ok(Some(s)) = child.try_wait() {
            return Some(s);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Process ids whose parent is `ppid` (from /proc).
pub fn children_of(ppid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for entry in dir.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Some(parent) = parent_of(pid) {
            if parent == ppid {
                out.push(pid);
            }
        }
    }
    out
}

fn parent_of(pid: u32) -> Option<u32> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid ...: comm may hold spaces, so split after ')'.
    let rest = &stat[stat.rfind(')')? + 2..];
    rest.split_whitespace().nth(1)?.parse().ok()
}

/// Whether a process exists and is not a zombie.
pub fn is_running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rfind(')')
            .map(|i| !stat[i + 2..].starts_with('Z'))
            .unwrap_or(false),
        Err(_) => false,
    }
}
