//! `paulctl up`: start the rig's services (the `[launch]` list) as child
//! processes, wait until each has declared its liveliness, report, then
//! supervise them until a signal (starting a dead one again), and stop them
//! together.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use paul_common::runner::Shutdown;
use paul_common::session::ZenohArgs;
use paul_common::{Keys, LoadedConfig};

use crate::alive::wait_alive;
use crate::launcher::{self, LaunchError, LaunchPlan};

/// Every service of the rig, by the name used in keys, configs and binaries
/// (`paul-<name>`): what `up` starts when `[launch] services` is not given.
pub const SERVICES: &[&str] = &[
    "sim",
    "valves",
    "camera",
    "triangulator",
    "recorder",
    "solver",
    "viz",
];

/// The services `paulctl up` starts, in order: `[launch] services`, or every
/// service; an unknown name is refused, naming the field.
pub fn launch_list(cfg: &LoadedConfig) -> anyhow::Result<Vec<String>> {
    let Some(list) = &cfg.rig.launch.services else {
        return Ok(SERVICES.iter().map(|s| s.to_string()).collect());
    };
    for (i, name) in list.iter().enumerate() {
        if !SERVICES.contains(&name.as_str()) {
            anyhow::bail!(
                "rig config {}: field `launch.services[{i}]`: expected one of {}, got {name:?}",
                cfg.path.display(),
                SERVICES.join(", ")
            );
        }
    }
    Ok(list.clone())
}

/// How `up` runs.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// Folder of the paul-* binaries (default: beside paulctl).
    pub bin_dir: Option<PathBuf>,
    /// How long every service gets to come alive.
    pub alive_timeout: Duration,
    /// How long a service gets to stop after SIGTERM before SIGKILL.
    pub grace: Duration,
}

/// Runs the rig until `shutdown` fires or a service that keeps dying is
/// given up on (one that dies is started again after a back-off).
pub async fn up(
    opts: UpOptions,
    cfg: LoadedConfig,
    zenoh: &ZenohArgs,
    shutdown: Shutdown,
) -> anyhow::Result<ExitCode> {
    let bin_dir = match opts.bin_dir {
        Some(d) => d,
        None => std::env::current_exe()
            .context("locating paulctl")?
            .parent()
            .context("paulctl has no folder")?
            .to_path_buf(),
    };
    let config = std::path::absolute(&cfg.path).unwrap_or(cfg.path.clone());
    let plan = LaunchPlan {
        config,
        bin_dir,
        services: launch_list(&cfg)?,
        extra_args: vec![],
        cameras: cfg.rig.cameras.iter().map(|c| c.name.clone()).collect(),
        grace: opts.grace,
    };
    let mut rig = match launcher::start(&plan).await {
        Ok(rig) => rig,
        Err(e) => return Ok(failed(e)),
    };
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let session = paul_common::session::open(&cfg, paul_common::session::Participant::Tool, zenoh)
        .await
        .context("joining the rig's zenoh network")?;

    // Wait for every process's liveliness (each camera's own), unless one
    // dies or we are stopped first.
    let expected: Vec<String> = plan.processes().into_iter().map(|p| p.0).collect();
    let started = Instant::now();
    let mut stopped = false;
    let waited = tokio::select! {
        r = wait_alive(&session, &keys, &expected, opts.alive_timeout) => {
            r.map(Some).map_err(|e| match e {
                crate::alive::AliveError::Timeout { service, secs } => LaunchError::NotAlive { service, secs },
                other => LaunchError::NotAlive { service: other.to_string(), secs: opts.alive_timeout.as_secs() },
            })
        }
        r = rig.supervise(shutdown.clone().wait()) => { stopped = true; r.map(|()| None) }
    };
    match waited {
        Ok(Some(st)) => {
            println!(
                "rig {} up in {:.1} s:\n{}",
                cfg.rig.rig.id,
                started.elapsed().as_secs_f64(),
                st.table()
            );
            let _ = sd_notify::notify(false, &[sd_notify::NotifyState::Ready]);
        }
        Ok(None) => {} // stopped before it was up
        Err(e) => {
            rig.stop(plan.grace).await;
            return Ok(failed(e));
        }
    }
    let result = if stopped {
        Ok(())
    } else {
        rig.supervise(shutdown.wait()).await
    };
    let _ = session.close().await;
    let unclean = rig.stop(plan.grace).await;
    if let Err(e) = result {
        return Ok(failed(e));
    }
    if let Some((service, why)) = unclean.first() {
        eprintln!("paulctl: service {service} did not stop cleanly: {why}");
        return Ok(ExitCode::FAILURE);
    }
    println!("rig {} stopped", cfg.rig.rig.id);
    Ok(ExitCode::SUCCESS)
}

fn failed(e: LaunchError) -> ExitCode {
    eprintln!("paulctl: {e}");
    ExitCode::FAILURE
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(text: &str) -> LoadedConfig {
        LoadedConfig {
            path: "rig.toml".into(),
            rig: paul_common::RigConfig::from_toml(text).unwrap(),
        }
    }

    #[test]
    fn every_service_by_default() {
        assert_eq!(
            launch_list(&config("[rig]\nid = \"x\"\n")).unwrap(),
            SERVICES
        );
    }

    #[test]
    fn unknown_launch_service_is_refused() {
        let err = launch_list(&config(
            "[rig]\nid = \"x\"\n[launch]\nservices = [\"sim\", \"coffee\"]\n",
        ))
        .unwrap_err();
        assert!(err.to_string().contains("launch.services[1]"), "{err}");
        assert!(err.to_string().contains("\"coffee\""), "{err}");
    }
}
