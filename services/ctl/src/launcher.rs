//! `paulctl up`: starts the rig's services as child processes, as a launch
//! file does.
//!
//! Each child is `paul-<service> --config <rig file>`, found beside `paulctl`
//! (or in `--bin-dir`). Its stdout and stderr lines are printed prefixed with
//! the service name. The launcher waits until every service's liveliness
//! token is up, prints the rig status, then supervises: a child that dies is
//! started again after a back-off (0.5 s, doubling up to 8 s), as systemd's
//! `Restart=on-failure` does, and the launcher says so; a service that dies
//! [`MAX_QUICK_FAILURES`] times within [`FAILURE_WINDOW`] is given up on,
//! and then, or on SIGINT/SIGTERM, every child is stopped (SIGTERM, then
//! SIGKILL after a grace period) in reverse start order. Children are in
//! their own process groups and get SIGTERM if the launcher itself dies, so
//! none is orphaned.

use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use tokio::io::{AsyncBufReadExt, AsyncRead, BufReader};
use tokio::process::{Child, Command};

/// What to launch.
#[derive(Debug, Clone)]
pub struct LaunchPlan {
    /// The rig file handed to every service.
    pub config: PathBuf,
    /// Folder holding the `paul-<service>` binaries.
    pub bin_dir: PathBuf,
    /// Services in start order.
    pub services: Vec<String>,
    /// Extra arguments passed to every service (zenoh overrides…).
    pub extra_args: Vec<String>,
    /// The rig's cameras (`[[cameras]]` names): `camera` runs one process per
    /// camera, `paul-camera --camera <name>`, labelled `camera:<name>`.
    pub cameras: Vec<String>,
    /// How long a child gets between SIGTERM and SIGKILL.
    pub grace: Duration,
    /// `paulctl up --router`: the zenohd binary and its config, started
    /// first (labelled `router`) and supervised like the services.
    pub router: Option<(PathBuf, PathBuf)>,
    /// A folder of `<service>@<namespace>.cred` files: each service signs in
    /// with its own (`--zenoh-credentials`).
    pub credentials: Option<(PathBuf, String)>,
}

impl LaunchPlan {
    /// The processes to start, in order: (label, the binary's service, its
    /// own arguments). The label is the service, or `camera:<name>` for each
    /// camera; it is also what `paulctl up` waits to see alive.
    pub fn processes(&self) -> Vec<(String, &str, Vec<String>)> {
        self.services
            .iter()
            .flat_map(|s| match s.as_str() {
                "camera" if !self.cameras.is_empty() => self
                    .cameras
                    .iter()
                    .map(|c| {
                        (
                            format!("camera:{c}"),
                            s.as_str(),
                            vec!["--camera".to_string(), c.clone()],
                        )
                    })
                    .collect(),
                _ => vec![(s.clone(), s.as_str(), vec![])],
            })
            .collect()
    }
}

/// Why the rig stopped other than by request.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error("service {service} failed to start: {path}: {source}")]
    Spawn {
        service: String,
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("service {service} died ({status})")]
    Died { service: String, status: String },
    #[error("service {service} did not come alive within {secs} s")]
    NotAlive { service: String, secs: u64 },
}

impl LaunchError {
    /// The service the error is about.
    pub fn service(&self) -> &str {
        match self {
            LaunchError::Spawn { service, .. }
            | LaunchError::Died { service, .. }
            | LaunchError::NotAlive { service, .. } => service,
        }
    }
}

/// The first restart of a dead service waits this long; each further one
/// twice as long, up to [`RESTART_MAX`].
pub const RESTART_FIRST: Duration = Duration::from_millis(500);
pub const RESTART_MAX: Duration = Duration::from_secs(8);
/// A service that dies this many times within [`FAILURE_WINDOW`] is given up on.
pub const MAX_QUICK_FAILURES: usize = 5;
pub const FAILURE_WINDOW: Duration = Duration::from_secs(60);

/// What `paulctl up --router` shows of the router's log (unless RUST_LOG
/// says otherwise): its warnings. (Refused sign-ins are said by the client
/// refused; the router's unit logs them too, at the cost of a line per link.)
pub const ROUTER_LOG: &str = "warn";

/// One child and how to start it again.
struct Supervised {
    label: String,
    path: PathBuf,
    args: Vec<String>,
    /// Environment variables set for it (the router's log level).
    env: Vec<(String, String)>,
    child: Child,
    failures: Vec<Instant>,
}

/// The running children of one `up`.
pub struct Rig {
    children: Vec<Supervised>,
    width: usize,
}

/// Starts one child: its own process group, SIGTERM when the launcher
/// dies, its output prefixed with its padded label.
fn spawn(
    path: &Path,
    args: &[String],
    env: &[(String, String)],
    name: String,
) -> std::io::Result<Child> {
    let mut cmd = Command::new(path);
    cmd.args(args)
        .envs(env.iter().cloned())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0)
        .kill_on_drop(true);
    // SAFETY: prctl(2) is async-signal-safe; the closure touches no shared state.
    unsafe {
        cmd.pre_exec(|| {
            nix::sys::prctl::set_pdeathsig(Signal::SIGTERM)?;
            Ok(())
        });
    }
    let mut child = cmd.spawn()?;
    if let Some(out) = child.stdout.take() {
        tokio::spawn(prefix_lines(name.clone(), out));
    }
    if let Some(err) = child.stderr.take() {
        tokio::spawn(prefix_lines(name, err));
    }
    Ok(child)
}

/// The wait before restarting a service that has failed `n` times (n ≥ 1).
pub fn backoff(n: usize) -> Duration {
    let factor = 1u32 << (n.saturating_sub(1)).min(16);
    (RESTART_FIRST * factor).min(RESTART_MAX)
}

/// The binary of `service` in `bin_dir`.
pub fn binary(bin_dir: &Path, service: &str) -> PathBuf {
    bin_dir.join(format!("paul-{service}"))
}

/// Starts every service of the plan; on a spawn failure the ones already
/// started are stopped before the error is returned.
pub async fn start(plan: &LaunchPlan) -> Result<Rig, LaunchError> {
    let processes = plan.processes();
    let width = processes
        .iter()
        .map(|p| p.0.len())
        .max()
        .unwrap_or(0)
        .max(6);
    let mut rig = Rig {
        children: Vec::new(),
        width,
    };
    type Process = (String, PathBuf, Vec<String>, Vec<(String, String)>);
    let mut all: Vec<Process> = Vec::new();
    if let Some((zenohd, config)) = &plan.router {
        let log = std::env::var("RUST_LOG").unwrap_or_else(|_| ROUTER_LOG.to_string());
        let args = vec!["-c".to_string(), config.display().to_string()];
        let env = vec![("RUST_LOG".to_string(), log)];
        all.push(("router".into(), zenohd.clone(), args, env));
    }
    for (service, binary_of, own_args) in &processes {
        let path = binary(&plan.bin_dir, binary_of);
        let mut args = vec!["--config".to_string(), plan.config.display().to_string()];
        args.extend(plan.extra_args.iter().cloned());
        args.extend(own_args.iter().cloned());
        if let Some((dir, ns)) = &plan.credentials {
            let file = dir.join(format!("{binary_of}@{ns}.cred"));
            args.extend([
                "--zenoh-credentials".to_string(),
                file.display().to_string(),
            ]);
        }
        all.push((service.clone(), path, args, vec![]));
    }
    for (service, path, args, env) in all {
        match spawn(&path, &args, &env, format!("{service:>width$}")) {
            Ok(child) => rig.children.push(Supervised {
                label: service,
                path,
                args,
                env,
                child,
                failures: Vec::new(),
            }),
            Err(source) => {
                rig.stop(plan.grace).await;
                return Err(LaunchError::Spawn {
                    service,
                    path,
                    source,
                });
            }
        }
    }
    Ok(rig)
}

async fn prefix_lines(name: String, stream: impl AsyncRead + Unpin) {
    let mut lines = BufReader::new(stream).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        println!("{name} | {line}");
    }
}

impl Rig {
    /// Process ids of the children, by service.
    pub fn pids(&self) -> Vec<(String, u32)> {
        self.children
            .iter()
            .filter_map(|s| s.child.id().map(|p| (s.label.clone(), p)))
            .collect()
    }

    /// The first child that has exited, with its status, if any.
    fn poll_exited(&mut self) -> Option<(usize, ExitStatus)> {
        for (i, s) in self.children.iter_mut().enumerate() {
            if let Ok(Some(status)) = s.child.try_wait() {
                return Some((i, status));
            }
        }
        None
    }

    /// Supervises until `shutdown` resolves (`Ok`): a child that dies is
    /// started again after its back-off; `Err` names a service given up on
    /// (or that could not be started again).
    pub async fn supervise(
        &mut self,
        shutdown: impl Future<Output = ()>,
    ) -> Result<(), LaunchError> {
        tokio::pin!(shutdown);
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                _ = &mut shutdown => return Ok(()),
                _ = tick.tick() => {}
            }
            let Some((i, status)) = self.poll_exited() else {
                continue;
            };
            let now = Instant::now();
            let s = &mut self.children[i];
            s.failures
                .retain(|t| now.duration_since(*t) < FAILURE_WINDOW);
            s.failures.push(now);
            let n = s.failures.len();
            if n >= MAX_QUICK_FAILURES {
                return Err(LaunchError::Died {
                    service: s.label.clone(),
                    status: format!(
                        "{}; {n} times within {} s: given up",
                        describe(status),
                        FAILURE_WINDOW.as_secs()
                    ),
                });
            }
            let wait = backoff(n);
            eprintln!(
                "paulctl: service {} died ({}); starting it again in {:.1} s \
                 (failure {n} of {MAX_QUICK_FAILURES} allowed within {} s)",
                s.label,
                describe(status),
                wait.as_secs_f64(),
                FAILURE_WINDOW.as_secs()
            );
            tokio::select! {
                _ = &mut shutdown => return Ok(()),
                _ = tokio::time::sleep(wait) => {}
            }
            let s = &mut self.children[i];
            let name = format!("{:>w$}", s.label, w = self.width);
            match spawn(&s.path, &s.args, &s.env, name) {
                Ok(child) => s.child = child,
                Err(source) => {
                    return Err(LaunchError::Spawn {
                        service: s.label.clone(),
                        path: s.path.clone(),
                        source,
                    })
                }
            }
        }
    }

    /// Stops every child in reverse start order: SIGTERM, then SIGKILL after
    /// `grace`. Returns the services that did not exit cleanly.
    pub async fn stop(&mut self, grace: Duration) -> Vec<(String, String)> {
        for s in self.children.iter().rev() {
            if let Some(pid) = s.child.id() {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
            }
        }
        let deadline = tokio::time::Instant::now() + grace;
        let mut unclean = Vec::new();
        for Supervised {
            label: service,
            child,
            ..
        } in self.children.iter_mut().rev()
        {
            let status = match tokio::time::timeout_at(deadline, child.wait()).await {
                Ok(Ok(status)) => status,
                _ => {
                    let _ = child.start_kill();
                    let _ = child.wait().await;
                    tracing::warn!("{service} did not stop within {grace:?}: killed");
                    unclean.push((service.clone(), "killed after the grace period".into()));
                    continue;
                }
            };
            // zenohd ends on SIGTERM by the signal itself: that is its clean stop.
            use std::os::unix::process::ExitStatusExt as _;
            let router_stopped =
                service == "router" && status.signal() == Some(Signal::SIGTERM as i32);
            if !status.success() && !router_stopped {
                unclean.push((service.clone(), describe(status)));
            }
        }
        self.children.clear();
        unclean
    }
}

/// A person-readable exit status.
pub fn describe(status: ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(code), _) => format!("exit status {code}"),
        (None, Some(sig)) => format!("killed by signal {sig}"),
        _ => "unknown exit".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(dir: &Path, services: &[&str]) -> LaunchPlan {
        LaunchPlan {
            config: PathBuf::from("rig.toml"),
            bin_dir: dir.to_path_buf(),
            services: services.iter().map(|s| s.to_string()).collect(),
            extra_args: vec![],
            cameras: vec![],
            grace: Duration::from_secs(2),
            router: None,
            credentials: None,
        }
    }

    fn script(dir: &Path, name: &str, body: &str) {
        use std::os::unix::fs::PermissionsExt;
        let p = dir.join(format!("paul-{name}"));
        std::fs::write(&p, format!("#!/bin/sh\n{body}\n")).unwrap();
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    }

    #[tokio::test]
    async fn the_camera_service_runs_once_per_camera() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("args");
        script(
            dir.path(),
            "camera",
            &format!("echo \"$@\" >> {}; exec sleep 30", log.display()),
        );
        let mut p = plan(dir.path(), &["camera"]);
        p.cameras = vec!["cam0".into(), "cam1".into()];
        let mut rig = start(&p).await.unwrap();
        let names: Vec<String> = rig.pids().into_iter().map(|(s, _)| s).collect();
        assert_eq!(names, ["camera:cam0", "camera:cam1"]);
        let deadline = std::time::Instant::now() + Duration::from_secs(5);
        let mut lines = Vec::new();
        while std::time::Instant::now() < deadline {
            let text = std::fs::read_to_string(&log).unwrap_or_default();
            lines = text.lines().map(String::from).collect::<Vec<_>>();
            if lines.len() == 2 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        lines.sort();
        assert_eq!(
            lines,
            [
                "--config rig.toml --camera cam0",
                "--config rig.toml --camera cam1"
            ]
        );
        rig.stop(Duration::from_secs(2)).await;
    }

    #[tokio::test]
    async fn a_missing_binary_is_named() {
        let dir = tempfile::tempdir().unwrap();
        script(dir.path(), "sim", "exec sleep 30");
        let err = start(&plan(dir.path(), &["sim", "valves"]))
            .await
            .err()
            .unwrap();
        assert_eq!(err.service(), "valves");
        assert!(err.to_string().contains("paul-valves"), "{err}");
    }

    #[tokio::test]
    async fn a_child_that_dies_is_started_again() {
        let dir = tempfile::tempdir().unwrap();
        let marker = dir.path().join("ran-once");
        // Dies the first time, runs the second.
        script(
            dir.path(),
            "valves",
            &format!(
                "if [ -e {m} ]; then exec sleep 30; fi; touch {m}; exit 3",
                m = marker.display()
            ),
        );
        let mut rig = start(&plan(dir.path(), &["valves"])).await.unwrap();
        let first = rig.pids()[0].1;
        let r = tokio::time::timeout(
            Duration::from_secs(3),
            rig.supervise(std::future::pending()),
        )
        .await;
        assert!(r.is_err(), "supervise gave up: {r:?}");
        let again = rig.pids()[0].1;
        assert_ne!(first, again, "a new process");
        assert!(kill(Pid::from_raw(again as i32), None).is_ok(), "it runs");
        rig.stop(Duration::from_secs(2)).await;
    }

    #[test]
    fn the_backoff_doubles_up_to_its_cap() {
        assert_eq!(backoff(1), Duration::from_millis(500));
        assert_eq!(backoff(2), Duration::from_secs(1));
        assert_eq!(backoff(4), Duration::from_secs(4));
        assert_eq!(backoff(9), RESTART_MAX);
    }

    #[tokio::test]
    async fn a_dying_child_is_named_and_the_others_are_stopped() {
        let dir = tempfile::tempdir().unwrap();
        script(dir.path(), "sim", "exec sleep 30");
        script(dir.path(), "valves", "sleep 0.3; exit 3");
        let mut rig = start(&plan(dir.path(), &["sim", "valves"])).await.unwrap();
        let pids = rig.pids();
        let err = rig.supervise(std::future::pending()).await.unwrap_err();
        assert_eq!(err.service(), "valves");
        assert!(err.to_string().contains("exit status 3"), "{err}");
        assert!(err.to_string().contains("given up"), "{err}");
        rig.stop(Duration::from_secs(2)).await;
        for (_, pid) in pids {
            let alive = kill(Pid::from_raw(pid as i32), None).is_ok();
            assert!(!alive, "child {pid} still alive");
        }
    }

    #[tokio::test]
    async fn stop_terminates_children_that_honour_sigterm() {
        let dir = tempfile::tempdir().unwrap();
        script(
            dir.path(),
            "sim",
            "trap 'exit 0' TERM; while true; do sleep 0.05; done",
        );
        let mut rig = start(&plan(dir.path(), &["sim"])).await.unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        let unclean = rig.stop(Duration::from_secs(3)).await;
        assert!(unclean.is_empty(), "{unclean:?}");
    }
}
