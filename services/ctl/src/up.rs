//! `paulctl up`: start the rig's services (the `[launch]` list) as child
//! processes, wait until each has declared its liveliness, report, then
//! supervise them until a signal (starting a dead one again), and stop them
//! together. With `--router`, a `zenohd` router first, every service its
//! client, each signing in with its own credentials (a one-machine trial of
//! a deployment across machines, deploy/README.md).

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use paul_common::runner::Shutdown;
use paul_common::session::ZenohArgs;
use paul_common::{Keys, LoadedConfig};

use crate::launcher::{self, LaunchError, LaunchPlan};
use paul_common::alive::wait_alive;

/// Every service of the rig, by the name used in keys, configs and binaries
/// (`paul-<name>`), in start order: what `up` starts when `[launch] services`
/// is not given. The one list, with the access table's users
/// ([`paul_common::access::SERVICES`]).
pub use paul_common::access::SERVICES;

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
    /// A zenohd config: start the router first and make every service its client.
    pub router: Option<PathBuf>,
    /// A folder of `<user>.cred` files (`paulctl router passwords`).
    pub credentials: Option<PathBuf>,
}

/// Where the `zenohd` binary is: on the PATH, beside paulctl, or where
/// `cargo install` puts it.
pub fn find_zenohd(bin_dir: &std::path::Path) -> anyhow::Result<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    let home_cargo = std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo/bin"));
    std::env::split_paths(&path)
        .chain([bin_dir.to_path_buf()])
        .chain(home_cargo)
        .map(|d| d.join("zenohd"))
        .find(|p| p.is_file())
        .context(
            "zenohd not found on the PATH: install it with `scripts/setup.sh` \
             (cargo install --locked zenohd --version 1.10.2)",
        )
}

/// Waits (up to `limit`) until the router just started accepts connections
/// at `endpoint`, so paulctl's own session does not fail before it listens.
async fn wait_for_router(endpoint: &str, limit: Duration) {
    let addr = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    let deadline = Instant::now() + limit;
    while Instant::now() < deadline {
        if tokio::net::TcpStream::connect(addr).await.is_ok() {
            return;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// The endpoint a client on this machine reaches a router config's first
/// listen endpoint at (an unspecified address becomes loopback).
pub fn router_endpoint(router_config: &std::path::Path) -> anyhow::Result<String> {
    let cfg = zenoh::Config::from_file(router_config)
        .map_err(|e| anyhow::anyhow!("router config {}: {e}", router_config.display()))?;
    let listen: Vec<String> = cfg
        .get_json("listen/endpoints")
        .ok()
        .and_then(|j| serde_json::from_str(&j).ok())
        .unwrap_or_default();
    let first = listen.first().with_context(|| {
        format!(
            "router config {}: `listen.endpoints` is empty: name where services connect",
            router_config.display()
        )
    })?;
    Ok(first
        .replace("0.0.0.0", "127.0.0.1")
        .replace("[::]", "[::1]"))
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
    let ns = cfg.rig.rig.namespace.clone();
    let mut zenoh = zenoh.clone();
    let mut extra_args = vec![];
    let router = match &opts.router {
        Some(rc) => {
            let ep = router_endpoint(rc)?;
            extra_args = vec!["-m".into(), "client".into(), "-e".into(), ep.clone()];
            zenoh.mode = Some(paul_common::config::ZenohMode::Client);
            zenoh.connect = vec![ep];
            Some((find_zenohd(&bin_dir)?, std::path::absolute(rc)?))
        }
        None => None,
    };
    if let (Some(dir), None) = (&opts.credentials, &zenoh.zenoh_credentials) {
        let mine = dir.join(format!(
            "{}.cred",
            paul_common::access::user_name("operator", &Keys::new(&ns))
        ));
        zenoh.zenoh_credentials = Some(mine);
    }
    let plan = LaunchPlan {
        config,
        bin_dir,
        services: launch_list(&cfg)?,
        extra_args,
        cameras: cfg.rig.cameras.iter().map(|c| c.name.clone()).collect(),
        grace: opts.grace,
        router,
        credentials: opts.credentials.clone().map(|d| (d, ns)),
    };
    let mut rig = match launcher::start(&plan).await {
        Ok(rig) => rig,
        Err(e) => return Ok(failed(e)),
    };
    if let Some(ep) = zenoh.connect.first().filter(|_| plan.router.is_some()) {
        wait_for_router(ep, opts.alive_timeout).await;
    }
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let session = paul_common::session::open(&cfg, paul_common::session::Participant::Tool, &zenoh)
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
                paul_common::alive::AliveError::Timeout { service, secs } => LaunchError::NotAlive { service, secs },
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
    fn the_shipped_rigs_launch_every_service_in_order_each_on_its_own_port() {
        let deploy = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy");
        for (name, skipped) in [("sim.toml", None), ("paul.toml", Some("sim"))] {
            let cfg = paul_common::RigConfig::load(&deploy.join(name)).unwrap();
            let want: Vec<&str> = SERVICES
                .iter()
                .copied()
                .filter(|s| Some(*s) != skipped)
                .collect();
            assert_eq!(launch_list(&cfg).unwrap(), want, "{name}");
            let listen = &cfg.rig.zenoh.listen;
            for s in &want {
                assert!(listen.contains_key(*s), "{name}: zenoh.listen.{s}");
            }
            let mut ports: Vec<&String> = listen.values().collect();
            ports.sort();
            ports.dedup();
            assert_eq!(ports.len(), listen.len(), "{name}: a port each");
        }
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
