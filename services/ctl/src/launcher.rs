//! `paulctl up`: starts the rig's services as child processes, as a launch
//! file does.
//!
//! Each child is `paul-<service> --config <rig file>`, found beside `paulctl`
//! (or in `--bin-dir`). Its stdout and stderr lines are printed prefixed with
//! the service name. The launcher waits until every service's liveliness
//! token is up, prints the rig status, then supervises: when one child dies,
//! or on SIGINT/SIGTERM, it stops all of them (SIGTERM, then SIGKILL after a
//! grace period) in reverse start order. Children are in their own process
//! groups and get SIGTERM if the launcher itself dies, so none is orphaned.

use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::{ExitStatus, Stdio};
use std::time::Duration;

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

/// The running children of one `up`.
pub struct Rig {
    children: Vec<(String, Child)>,
}

/// The binary of `service` in `bin_dir`.
pub fn binary(bin_dir: &Path, service: &str) -> PathBuf {
    bin_dir.join(format!("paul-{service}"))
}

/// Starts every service of the plan; on a spawn failure the ones already
/// started are stopped before the error is returned.
pub async fn start(plan: &LaunchPlan) -> Result<Rig, LaunchError> {
    let mut rig = Rig {
        children: Vec::new(),
    };
    let processes = plan.processes();
    let width = processes.iter().map(|p| p.0.len()).max().unwrap_or(0);
    for (service, binary_of, own_args) in &processes {
        let path = binary(&plan.bin_dir, binary_of);
        let mut cmd = Command::new(&path);
        cmd.arg("--config")
            .arg(&plan.config)
            .args(&plan.extra_args)
            .args(own_args)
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
        match cmd.spawn() {
            Ok(mut child) => {
                let name = format!("{service:>width$}");
                if let Some(out) = child.stdout.take() {
                    tokio::spawn(prefix_lines(name.clone(), out));
                }
                if let Some(err) = child.stderr.take() {
                    tokio::spawn(prefix_lines(name, err));
                }
                rig.children.push((service.clone(), child));
            }
            Err(source) => {
                rig.stop(plan.grace).await;
                return Err(LaunchError::Spawn {
                    service: service.clone(),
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
            .filter_map(|(s, c)| c.id().map(|p| (s.clone(), p)))
            .collect()
    }

    /// Returns the first child that has exited, with its status, if any.
    fn poll_exited(&mut self) -> Option<(String, ExitStatus)> {
        for (service, child) in &mut self.children {
            if let Ok(Some(status)) = child.try_wait() {
                return Some((service.clone(), status));
            }
        }
        None
    }

    /// Waits until a child exits or `shutdown` resolves. `Ok` means shutdown
    /// was requested; `Err` names the child that died.
    pub async fn supervise(
        &mut self,
        shutdown: impl Future<Output = ()>,
    ) -> Result<(), LaunchError> {
        tokio::pin!(shutdown);
        let mut tick = tokio::time::interval(Duration::from_millis(100));
        loop {
            tokio::select! {
                _ = &mut shutdown => return Ok(()),
                _ = tick.tick() => {
                    if let Some((service, status)) = self.poll_exited() {
                        return Err(LaunchError::Died { service, status: describe(status) });
                    }
                }
            }
        }
    }

    /// Stops every child in reverse start order: SIGTERM, then SIGKILL after
    /// `grace`. Returns the services that did not exit cleanly.
    pub async fn stop(&mut self, grace: Duration) -> Vec<(String, String)> {
        for (_, child) in self.children.iter().rev() {
            if let Some(pid) = child.id() {
                let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
            }
        }
        let deadline = tokio::time::Instant::now() + grace;
        let mut unclean = Vec::new();
        for (service, child) in self.children.iter_mut().rev() {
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
            if !status.success() {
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
    async fn a_dying_child_is_named_and_the_others_are_stopped() {
        let dir = tempfile::tempdir().unwrap();
        script(dir.path(), "sim", "exec sleep 30");
        script(dir.path(), "valves", "sleep 0.3; exit 3");
        let mut rig = start(&plan(dir.path(), &["sim", "valves"])).await.unwrap();
        let pids = rig.pids();
        let err = rig.supervise(std::future::pending()).await.unwrap_err();
        assert_eq!(err.service(), "valves");
        assert!(err.to_string().contains("exit status 3"), "{err}");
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
