//! zenoh session set-up from the rig config and the command line.
//!
//! Default deployment (DESIGN §3): peer mode on loopback, multicast scouting
//! off, explicit endpoints. Each service listens on its own endpoint from
//! `[zenoh.listen]` and connects to every other service's, so the rig forms a
//! mesh with no router. A real rig may name a `zenohd` router in
//! `[zenoh] connect` and run services in client mode. zenoh's own command-line
//! conventions (`-m`, `-e`, `-l`, `--no-multicast-scouting`, `--zenoh-config`)
//! override the file, as in zenoh's example tools.

pub mod reason;

use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::time::Duration;

use crate::config::{LoadedConfig, ZenohMode};

/// zenoh's command-line conventions, flattened into every binary.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ZenohArgs {
    /// zenoh mode: peer, client or router (overrides `[zenoh] mode`).
    #[arg(short = 'm', long = "mode", value_enum, global = true)]
    pub mode: Option<ZenohMode>,
    /// Endpoint to connect to, e.g. tcp/192.0.2.10:7447 (repeatable; replaces the rig file's).
    #[arg(short = 'e', long = "connect", value_name = "ENDPOINT", global = true)]
    pub connect: Vec<String>,
    /// Endpoint to listen on, e.g. tcp/127.0.0.1:7450 (repeatable; replaces the rig file's).
    #[arg(short = 'l', long = "listen", value_name = "ENDPOINT", global = true)]
    pub listen: Vec<String>,
    /// Disable multicast scouting even if the rig file enables it.
    #[arg(long = "no-multicast-scouting", global = true)]
    pub no_multicast_scouting: bool,
    /// A full zenoh config file (JSON5) to start from.
    #[arg(long = "zenoh-config", value_name = "FILE", global = true)]
    pub zenoh_config: Option<PathBuf>,
    /// A `user:password` file (mode 600) to sign in to the router with;
    /// otherwise PAUL_ZENOH_USER and PAUL_ZENOH_PASSWORD, or a file named by
    /// PAUL_ZENOH_CREDENTIALS, or systemd's credential `zenoh`.
    #[arg(long = "zenoh-credentials", value_name = "FILE", global = true)]
    pub zenoh_credentials: Option<PathBuf>,
}

/// Why a zenoh session could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("zenoh config {file}: {message}")]
    ConfigFile { file: PathBuf, message: String },
    #[error("zenoh setting {key}: {message}")]
    Setting { key: String, message: String },
    #[error("zenoh listen endpoint {endpoint} ({field}) is already in use: stop the other process or choose another port")]
    PortInUse { endpoint: String, field: String },
    #[error("cannot open zenoh session: {0}")]
    Open(String),
    #[error("cannot sign in to the zenoh router at {endpoints} as {user}: {reason}")]
    Refused {
        endpoints: String,
        user: String,
        reason: String,
    },
    #[error("cannot reach the zenoh router at {endpoints}: {reason}")]
    Unreachable { endpoints: String, reason: String },
    #[error(transparent)]
    Credentials(#[from] crate::credentials::CredentialsError),
}

/// The endpoints a service ends up with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoints {
    pub mode: ZenohMode,
    pub listen: Vec<String>,
    pub connect: Vec<String>,
    pub multicast_scouting: bool,
    /// Where the listen endpoints came from, for error messages.
    pub listen_field: String,
}

/// Who joins the rig's zenoh network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Participant<'a> {
    /// A long-running service: listens on `zenoh.listen.<name>` and, in
    /// client mode, waits for its router (boot order, a router restart).
    Service(&'a str),
    /// A command-line tool or a test: listens on nothing of its own, connects
    /// to every service, and fails fast when there is no router.
    Tool,
}

/// Works out mode and endpoints for `who` (plain, no zenoh involved).
pub fn endpoints(cfg: &LoadedConfig, who: Participant<'_>, args: &ZenohArgs) -> Endpoints {
    let service = match who {
        Participant::Service(name) => name,
        Participant::Tool => "",
    };
    let z = &cfg.rig.zenoh;
    let mode = args.mode.unwrap_or(z.mode);
    // A client talks to its router only: it listens on nothing and connects
    // to the router endpoints (`[zenoh] connect` or `-e`), not to services.
    let (listen, listen_field) = if mode == ZenohMode::Client {
        (vec![], "--listen".to_string())
    } else if !args.listen.is_empty() {
        (args.listen.clone(), "--listen".to_string())
    } else {
        (
            z.listen.get(service).cloned().into_iter().collect(),
            format!("zenoh.listen.{service}"),
        )
    };
    let connect = if !args.connect.is_empty() {
        args.connect.clone()
    } else if mode == ZenohMode::Client {
        z.connect.clone()
    } else {
        let mut c: Vec<String> = z
            .listen
            .iter()
            .filter(|(name, ep)| name.as_str() != service && !listen.contains(ep))
            .map(|(_, ep)| ep.clone())
            .collect();
        c.extend(z.connect.iter().cloned());
        c
    };
    Endpoints {
        mode,
        listen,
        connect,
        multicast_scouting: z.multicast_scouting && !args.no_multicast_scouting,
        listen_field,
    }
}

/// Builds the zenoh config for `who`.
pub fn zenoh_config(
    cfg: &LoadedConfig,
    who: Participant<'_>,
    args: &ZenohArgs,
) -> Result<(zenoh::Config, Endpoints), SessionError> {
    let file = args
        .zenoh_config
        .clone()
        .or_else(|| cfg.rig.zenoh.config_file.as_ref().map(|p| cfg.resolve(p)));
    let mut zc = match &file {
        Some(f) => zenoh::Config::from_file(f).map_err(|e| SessionError::ConfigFile {
            file: f.clone(),
            message: e.to_string(),
        })?,
        None => zenoh::Config::default(),
    };
    let ep = endpoints(cfg, who, args);
    let set = |zc: &mut zenoh::Config, key: &str, value: String| {
        zc.insert_json5(key, &value)
            .map_err(|e| SessionError::Setting {
                key: key.to_string(),
                message: e.to_string(),
            })
    };
    set(&mut zc, "mode", json(&ep.mode))?;
    // A zenoh config file given on its own keeps its endpoints unless the rig
    // file or the command line name some.
    if file.is_none() || !ep.listen.is_empty() {
        set(&mut zc, "listen/endpoints", json(&ep.listen))?;
    }
    if file.is_none() || !ep.connect.is_empty() {
        set(&mut zc, "connect/endpoints", json(&ep.connect))?;
    }
    set(
        &mut zc,
        "scouting/multicast/enabled",
        json(&ep.multicast_scouting),
    )?;
    let env = |k: &str| std::env::var(k).ok();
    if let Some(c) = crate::credentials::resolve(args.zenoh_credentials.as_deref(), env)? {
        set(&mut zc, "transport/auth/usrpwd/user", json(&c.user))?;
        set(&mut zc, "transport/auth/usrpwd/password", json(&c.password))?;
    }
    Ok((zc, ep))
}

fn json<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_string(v).expect("plain values serialise")
}

/// Refuses a TCP listen endpoint whose port another process already holds,
/// with a message that names it (zenoh's own error is long and generic).
pub fn check_listen_ports(ep: &Endpoints) -> Result<(), SessionError> {
    for endpoint in &ep.listen {
        let Some(addr) = endpoint.strip_prefix("tcp/") else {
            continue;
        };
        let addr = addr.split('#').next().unwrap_or(addr);
        let Ok(sock) = addr.parse::<SocketAddr>() else {
            continue;
        };
        if sock.port() == 0 {
            continue;
        }
        if let Err(e) = TcpListener::bind(sock) {
            if e.kind() == std::io::ErrorKind::AddrInUse {
                return Err(SessionError::PortInUse {
                    endpoint: endpoint.clone(),
                    field: ep.listen_field.clone(),
                });
            }
        }
    }
    Ok(())
}

/// Opens the zenoh session for `who`.
pub async fn open(
    cfg: &LoadedConfig,
    who: Participant<'_>,
    args: &ZenohArgs,
) -> Result<zenoh::Session, SessionError> {
    let (zc, ep) = zenoh_config(cfg, who, args)?;
    check_listen_ports(&ep)?;
    if ep.mode != ZenohMode::Client {
        return zenoh::open(zc)
            .await
            .map_err(|e| SessionError::Open(crate::one_line(&e.to_string())));
    }
    // A client: one attempt at a time, so that a router that refuses us is
    // told apart from one that is not there yet. A service started before
    // its router (boot order, a router restart) waits for it, saying so once;
    // a tool fails fast; a refusal (password, user, certificate) ends both,
    // with zenoh's reason.
    let endpoints = ep.connect.join(", ");
    let user = zc
        .get_json("transport/auth/usrpwd/user")
        .ok()
        .and_then(|u| serde_json::from_str::<Option<String>>(&u).ok().flatten())
        .map_or_else(
            || "an unauthenticated client".to_string(),
            |u| format!("user {u}"),
        );
    let mut said = false;
    let mut refusals = 0;
    loop {
        reason::take();
        let err = match zenoh::open(zc.clone()).await {
            Ok(session) => return Ok(session),
            Err(e) => crate::one_line(&e.to_string()),
        };
        let why = reason::take().unwrap_or(err);
        // Refused: the router is there and turned us away twice running (a
        // router that has just begun to listen is not a refusal).
        if !reason::is_absence(&why) && any_reachable(&ep.connect).await {
            refusals += 1;
            if refusals >= 2 {
                return Err(SessionError::Refused {
                    endpoints,
                    user,
                    reason: why,
                });
            }
            tokio::time::sleep(ROUTER_RETRY).await;
            continue;
        }
        refusals = 0;
        if !matches!(who, Participant::Service(_)) {
            return Err(SessionError::Unreachable {
                endpoints,
                reason: why,
            });
        }
        if !said {
            tracing::warn!("waiting for the zenoh router at {endpoints} ({why})");
            said = true;
        }
        tokio::time::sleep(ROUTER_RETRY).await;
    }
}

/// How often a service waiting for its router tries again.
pub const ROUTER_RETRY: Duration = Duration::from_millis(500);

/// Whether anything accepts a TCP connection at one of `endpoints`
/// (`tcp/…` or `tls/…`): the router is there, so a failed session was refused.
async fn any_reachable(endpoints: &[String]) -> bool {
    for ep in endpoints {
        let Some((_, addr)) = ep.split_once('/') else {
            continue;
        };
        let addr = addr.split('#').next().unwrap_or(addr);
        let probe = tokio::net::TcpStream::connect(addr);
        if let Ok(Ok(_)) = tokio::time::timeout(Duration::from_secs(1), probe).await {
            return true;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::RigConfig;

    fn loaded(text: &str) -> LoadedConfig {
        LoadedConfig {
            path: PathBuf::from("/etc/paul/rig.toml"),
            rig: RigConfig::from_toml(text).unwrap(),
        }
    }

    const MESH: &str = r#"
[rig]
id = "t"
[zenoh]
mode = "peer"
listen = { sim = "tcp/127.0.0.1:7450", valves = "tcp/127.0.0.1:7451" }
connect = ["tcp/127.0.0.1:7447"]
multicast_scouting = false
"#;

    #[test]
    fn a_service_listens_on_its_own_endpoint_and_connects_to_the_others() {
        let ep = endpoints(
            &loaded(MESH),
            Participant::Service("sim"),
            &ZenohArgs::default(),
        );
        assert_eq!(ep.mode, ZenohMode::Peer);
        assert_eq!(ep.listen, vec!["tcp/127.0.0.1:7450"]);
        assert_eq!(ep.connect, vec!["tcp/127.0.0.1:7451", "tcp/127.0.0.1:7447"]);
        assert!(!ep.multicast_scouting);
    }

    #[test]
    fn a_service_without_a_listen_endpoint_only_connects() {
        let ep = endpoints(&loaded(MESH), Participant::Tool, &ZenohArgs::default());
        assert!(ep.listen.is_empty());
        assert_eq!(ep.connect.len(), 3);
    }

    #[test]
    fn command_line_overrides_the_rig_file() {
        let args = ZenohArgs {
            mode: Some(ZenohMode::Client),
            connect: vec!["tcp/192.0.2.1:7447".into()],
            listen: vec![],
            no_multicast_scouting: true,
            zenoh_config: None,
            zenoh_credentials: None,
        };
        let ep = endpoints(&loaded(MESH), Participant::Service("sim"), &args);
        assert_eq!(ep.mode, ZenohMode::Client);
        assert_eq!(ep.connect, vec!["tcp/192.0.2.1:7447"]);
        assert!(ep.listen.is_empty(), "a client listens nowhere");
    }

    #[test]
    fn a_client_rig_file_needs_no_listen_table() {
        let cfg = loaded(
            "[rig]\nid = \"t\"\n[zenoh]\nmode = \"client\"\nconnect = [\"tls/192.0.2.1:7447\"]\n",
        );
        let ep = endpoints(&cfg, Participant::Service("valves"), &ZenohArgs::default());
        assert!(ep.listen.is_empty());
        assert_eq!(ep.connect, ["tls/192.0.2.1:7447"]);
    }

    #[test]
    fn a_client_connects_to_its_router_only_and_listens_on_nothing() {
        let text = MESH.replace("mode = \"peer\"", "mode = \"client\"");
        let ep = endpoints(
            &loaded(&text),
            Participant::Service("sim"),
            &ZenohArgs::default(),
        );
        assert_eq!(ep.mode, ZenohMode::Client);
        assert!(ep.listen.is_empty());
        assert_eq!(ep.connect, vec!["tcp/127.0.0.1:7447"]);
    }

    #[test]
    fn zenoh_accepts_the_built_config() {
        let (zc, _) = zenoh_config(
            &loaded(MESH),
            Participant::Service("valves"),
            &ZenohArgs::default(),
        )
        .unwrap();
        let listen = zc.get_json("listen/endpoints").unwrap();
        assert!(listen.contains("7451"), "{listen}");
        assert_eq!(zc.get_json("scouting/multicast/enabled").unwrap(), "false");
    }

    #[test]
    fn a_port_in_use_is_named() {
        let held = TcpListener::bind("127.0.0.1:0").unwrap();
        let port = held.local_addr().unwrap().port();
        let ep = Endpoints {
            mode: ZenohMode::Peer,
            listen: vec![format!("tcp/127.0.0.1:{port}")],
            connect: vec![],
            multicast_scouting: false,
            listen_field: "zenoh.listen.sim".into(),
        };
        let err = check_listen_ports(&ep).unwrap_err().to_string();
        assert!(
            err.contains(&port.to_string()) && err.contains("zenoh.listen.sim"),
            "{err}"
        );
    }
}
