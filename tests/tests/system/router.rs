//! A rig behind a real `zenohd` router on loopback: `paulctl up --router`
//! starts the router first and every service as its client, each signed in
//! as itself, and starts a killed router again; a wrong password, an unknown
//! user, no credentials, an expired router certificate and one made for
//! another name are all refused with the reason, by paulctl and by a service,
//! which exits instead of retrying in silence.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::os::unix::fs::PermissionsExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use paul_integration::*;

fn ctl(args: &[&str]) -> Output {
    run_with_timeout(
        Command::new(bin("paulctl")).args(args),
        Duration::from_secs(60),
    )
}

fn ok(args: &[&str]) {
    let o = ctl(args);
    assert!(o.status.success(), "paulctl {args:?}: {}", output_text(&o));
}

/// The users' passwords and a router config in `d`, listening on `listen`.
fn router_files(d: &Path, listen: &str, certs: Option<&Path>) -> PathBuf {
    let ds = d.display().to_string();
    ok(&["router", "passwords", "--dir", &ds]);
    let dict = d.join("users.txt").display().to_string();
    let out = d.join("router.json5").display().to_string();
    let mut args = vec![
        "router",
        "config",
        "--listen",
        listen,
        "--dictionary",
        &dict,
        "--out",
        &out,
    ];
    let certs_s = certs.map(|c| c.display().to_string());
    match &certs_s {
        Some(c) => args.extend(["--certs", c.as_str()]),
        None => args.push("--no-tls"),
    }
    ok(&args);
    d.join("router.json5")
}

/// The simulated rig as a client of `endpoint`, launching the simulated
/// rig and the gateway only.
fn rig_config(d: &Path, endpoint: &str, zenoh_file: Option<&Path>) -> PathBuf {
    let cfg = client_config(d, endpoint, zenoh_file);
    let text = std::fs::read_to_string(&cfg).unwrap();
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("services = [") {
                "services = [\"sim\", \"valves\"]"
            } else {
                l
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&cfg, text + "\n").unwrap();
    cfg
}

/// `paulctl status` signed in with `cred`.
fn status_as(cfg: &Path, cred: &Path) -> Output {
    ctl(&[
        "status",
        "--config",
        cfg.to_str().unwrap(),
        "--zenoh-credentials",
        cred.to_str().unwrap(),
    ])
}

fn alive(cfg: &Path, cred: &Path) -> Vec<String> {
    let o = ctl(&[
        "status",
        "--json",
        "--wait-ms",
        "700",
        "--config",
        cfg.to_str().unwrap(),
        "--zenoh-credentials",
        cred.to_str().unwrap(),
    ]);
    if !o.status.success() {
        return vec![];
    }
    let st: paul_common::alive::Status = serde_json::from_slice(&o.stdout).unwrap();
    st.services
        .into_iter()
        .filter(|s| s.alive)
        .map(|s| s.service)
        .collect()
}

fn children_named(pid: u32, name: &str) -> Vec<u32> {
    children_of(pid)
        .into_iter()
        .filter(|p| {
            std::fs::read_to_string(format!("/proc/{p}/comm")).is_ok_and(|c| c.trim() == name)
        })
        .collect()
}

#[test]
fn paulctl_up_with_a_router_signs_every_service_in_and_restarts_a_dead_router() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let router = router_files(d, &ep, None);
    let cfg = rig_config(d, &ep, None);
    let log = std::fs::File::create(d.join("up.log")).unwrap();
    let mut up = Guard(
        Command::new(bin("paulctl"))
            .args([
                "up",
                "--config",
                cfg.to_str().unwrap(),
                "--router",
                router.to_str().unwrap(),
            ])
            .arg("--credentials")
            .arg(d)
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    );
    let up_log = || {
        let all = std::fs::read_to_string(d.join("up.log")).unwrap_or_default();
        let tail: Vec<&str> = all.lines().rev().take(25).collect();
        tail.into_iter().rev().collect::<Vec<_>>().join("\n")
    };
    let operator = d.join("operator@paul.cred");
    let both = |v: Vec<String>| v.contains(&"sim".to_string()) && v.contains(&"valves".to_string());
    assert!(
        wait_until(Duration::from_secs(40), || both(alive(&cfg, &operator))),
        "the rig did not come up behind its router:\n{}",
        up_log()
    );

    // Without credentials nothing is seen: the router refuses the session.
    let o = ctl(&["status", "--config", cfg.to_str().unwrap()]);
    assert!(
        !o.status.success(),
        "no credentials got in: {}",
        output_text(&o)
    );
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("unauthenticated"),
        "{}",
        output_text(&o)
    );

    // The router SIGKILLed: paulctl up starts it again, the services sign in again.
    let routers = children_named(up.0.id(), "zenohd");
    assert_eq!(routers.len(), 1, "one router under paulctl up: {routers:?}");
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(routers[0] as i32),
        nix::sys::signal::Signal::SIGKILL,
    )
    .unwrap();
    let killed = Instant::now();
    assert!(
        wait_until(Duration::from_secs(10), || {
            let r = children_named(up.0.id(), "zenohd");
            !r.is_empty() && r != routers
        }),
        "the router was not started again:\n{}",
        up_log()
    );
    assert!(
        wait_until(Duration::from_secs(40), || both(alive(&cfg, &operator))),
        "services did not sign in again after the router restart:\n{}",
        up_log()
    );
    let log = std::fs::read_to_string(d.join("up.log")).unwrap();
    assert!(
        log.contains("service router died"),
        "paulctl up says so: {log}"
    );
    println!(
        "FIGURES paulctl up --router: router SIGKILLed, started again and every service back in {:.1} s",
        killed.elapsed().as_secs_f64()
    );
    assert!(
        up.0.try_wait().unwrap().is_none(),
        "paulctl up died:\n{}",
        up_log()
    );
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(up.0.id() as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    let status = wait_timeout(&mut up.0, Duration::from_secs(20)).expect("paulctl up stops");
    assert!(status.success(), "{status:?}\n{}", up_log());
}

#[test]
fn refused_sign_ins_and_bad_certificates_are_named_and_a_service_exits() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let zenohd = paul_ctl::up::find_zenohd(&bin_dir()).expect("zenohd: run scripts/setup.sh");
    let start = |config: &Path, log: &str| {
        let log = std::fs::File::create(d.join(log)).unwrap();
        Guard(
            Command::new(&zenohd)
                .arg("-c")
                .arg(config)
                .env(
                    "RUST_LOG",
                    "info,zenoh_transport::unicast::establishment::accept=debug",
                )
                .stdout(Stdio::from(log.try_clone().unwrap()))
                .stderr(Stdio::from(log))
                .spawn()
                .unwrap(),
        )
    };
    let port = free_port();
    let ep = format!("tcp/127.0.0.1:{port}");
    let router = router_files(d, &ep, None);
    let _router = start(&router, "router.log");
    assert!(wait_until(Duration::from_secs(20), || {
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    }));
    let cfg = rig_config(d, &ep, None);
    let cfg_s = cfg.display().to_string();

    let private = |name: &str, body: &str| {
        let f = d.join(name);
        std::fs::write(&f, body).unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600)).unwrap();
        f.display().to_string()
    };
    let wrong = private("wrong.cred", "operator@paul:not-the-password\n");
    let unknown = private("unknown.cred", "mallory@paul:whatever\n");
    for (file, what) in [(&wrong, "a wrong password"), (&unknown, "an unknown user")] {
        let o = ctl(&["status", "--config", &cfg_s, "--zenoh-credentials", file]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains("wrong password"),
            "{what}: {}",
            output_text(&o)
        );
        println!("{what}: {}", err.trim());
    }
    // A credentials file others may read is refused before anything is sent.
    let open = d.join("open.cred");
    std::fs::copy(d.join("operator@paul.cred"), &open).unwrap();
    std::fs::set_permissions(&open, std::fs::Permissions::from_mode(0o644)).unwrap();
    let o = ctl(&[
        "status",
        "--config",
        &cfg_s,
        "--zenoh-credentials",
        open.to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("chmod 600"),
        "{}",
        output_text(&o)
    );

    // A service with a wrong password says so and exits, within seconds.
    let t0 = Instant::now();
    let mut valves = Command::new(bin("paul-valves"));
    valves.args(["--config", &cfg_s, "--zenoh-credentials", &wrong]);
    let o = run_with_timeout(&mut valves, Duration::from_secs(30));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("wrong password"),
        "{}",
        output_text(&o)
    );
    println!(
        "FIGURES a service with a wrong password exited in {:.1} s: {}",
        t0.elapsed().as_secs_f64(),
        err.lines().last().unwrap_or("")
    );
    let router_log = std::fs::read_to_string(d.join("router.log")).unwrap();
    assert!(
        router_log.contains("Invalid password") && router_log.contains("Invalid user"),
        "the router logs the refusals:\n{router_log}"
    );

    // TLS: a router whose certificate has expired, then one made for another name.
    for (days, names, why) in [
        ("-1", "127.0.0.1", "Expired"),
        ("30", "192.0.2.77", "not valid for name"),
    ] {
        let certs = d.join(format!("certs{days}"));
        let made = Command::new(root().join("deploy/zenoh/make-certs.sh"))
            .arg("-o")
            .arg(&certs)
            .args(["-d", days, names])
            .output()
            .unwrap();
        assert!(made.status.success(), "make-certs: {}", output_text(&made));
        let port = free_port();
        let tls = format!("tls/127.0.0.1:{port}");
        let sub = d.join(format!("tls{days}"));
        std::fs::create_dir_all(&sub).unwrap();
        let router = router_files(&sub, &tls, Some(&certs));
        let _r = start(&router, &format!("router-tls{days}.log"));
        assert!(wait_until(Duration::from_secs(20), || {
            std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
        }));
        let client = sub.join("client.json5");
        std::fs::write(
            &client,
            format!(
                "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {:?} }} }} }} }}",
                certs.join("ca.pem").display().to_string()
            ),
        )
        .unwrap();
        let cfg = rig_config(&sub, &tls, Some(&client));
        let o = status_as(&cfg, &sub.join("operator@paul.cred"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(why),
            "{why}: {}",
            output_text(&o)
        );
        println!("router certificate {why}: {}", err.trim());
    }

    // Mutual TLS: the router asks for a client certificate signed by the CA.
    let certs = d.join("mtls-certs");
    let made = Command::new(root().join("deploy/zenoh/make-certs.sh"))
        .arg("-o")
        .arg(&certs)
        .args(["--client", "lab-pc", "127.0.0.1"])
        .output()
        .unwrap();
    assert!(made.status.success(), "make-certs: {}", output_text(&made));
    let sub = d.join("mtls");
    std::fs::create_dir_all(&sub).unwrap();
    let port = free_port();
    let tls = format!("tls/127.0.0.1:{port}");
    let ds = sub.display().to_string();
    ok(&["router", "passwords", "--dir", &ds]);
    let router = sub.join("router.json5");
    ok(&[
        "router",
        "config",
        "--mtls",
        "--listen",
        &tls,
        "--certs",
        certs.to_str().unwrap(),
        "--dictionary",
        sub.join("users.txt").to_str().unwrap(),
        "--out",
        router.to_str().unwrap(),
    ]);
    let _r = start(&router, "router-mtls.log");
    assert!(wait_until(Duration::from_secs(20), || {
        std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
    }));
    let cred = sub.join("operator@paul.cred");
    let ca = certs.join("ca.pem").display().to_string();
    for (with_cert, name) in [(false, "without"), (true, "with")] {
        let mine = if with_cert {
            format!(
                ", enable_mtls: true, connect_certificate: {:?}, connect_private_key: {:?}",
                certs.join("lab-pc.pem").display().to_string(),
                certs.join("lab-pc-key.pem").display().to_string()
            )
        } else {
            String::new()
        };
        let client = sub.join(format!("client-{name}.json5"));
        std::fs::write(
            &client,
            format!(
                "{{ transport: {{ link: {{ tls: {{ root_ca_certificate: {ca:?}{mine} }} }} }} }}"
            ),
        )
        .unwrap();
        std::fs::create_dir_all(sub.join(name)).unwrap();
        let cfg = rig_config(&sub.join(name), &tls, Some(&client));
        let o = status_as(&cfg, &cred);
        assert_eq!(
            o.status.success(),
            with_cert,
            "mutual TLS {name} a client certificate: {}",
            output_text(&o)
        );
        println!(
            "mutual TLS {name} a client certificate: {}",
            if with_cert {
                "in".to_string()
            } else {
                String::from_utf8_lossy(&o.stderr).trim().to_string()
            }
        );
    }
}
