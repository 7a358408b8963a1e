//! Test hosts made of Linux network namespaces: a "switch" namespace holding
//! a bridge, and one namespace per host joined to it by a veth pair, each
//! host with its own address on a /24 of its own. The test process itself
//! may join the bridge too ([`Lab::join`]) to watch the rig. Made with `ip`
//! as root; everything is removed when the [`Lab`] is dropped, also when
//! the test fails.

use std::process::Command;

use rand::Rng;

/// One host of the lab.
#[derive(Debug, Clone)]
pub struct Host {
    /// Its name in the test (`rig`, `vision`, …).
    pub name: String,
    /// Its network namespace.
    pub netns: String,
    /// Its address on the bridge.
    pub ip: String,
    /// Its veth end inside the switch namespace (down = link dropped).
    switch_end: String,
}

/// A bridge and its hosts.
pub struct Lab {
    id: String,
    switch: String,
    subnet: String,
    hosts: Vec<Host>,
    /// The test process's own veth end, when it joined.
    joined: Option<String>,
}

/// Runs `ip` with `args`; `Err` with its output when it fails.
pub fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| format!("cannot run ip: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "ip {}: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

impl Lab {
    /// Makes the switch and one namespace per name. `Err` says why this
    /// machine cannot (not root, no `ip`, no namespaces).
    pub fn new(names: &[&str]) -> Result<Lab, String> {
        let mut rng = rand::thread_rng();
        let id: String = format!("{:04x}", rng.gen::<u16>());
        let subnet = format!("10.{}.{}", rng.gen_range(100..250), rng.gen_range(1..250));
        let switch = format!("paul-{id}-sw");
        let mut lab = Lab {
            id,
            switch,
            subnet,
            hosts: Vec::new(),
            joined: None,
        };
        ip(&["netns", "add", &lab.switch])?;
        lab.in_switch(&["link", "add", "br0", "type", "bridge"])?;
        lab.in_switch(&["link", "set", "br0", "up"])?;
        for (i, name) in names.iter().enumerate() {
            let host = Host {
                name: name.to_string(),
                netns: format!("paul-{}-{name}", lab.id),
                ip: format!("{}.{}", lab.subnet, i + 1),
                switch_end: format!("s{}{i}", lab.id),
            };
            let host_end = format!("h{}{i}", lab.id);
            ip(&["netns", "add", &host.netns])?;
            lab.hosts.push(host.clone());
            ip(&[
                "link",
                "add",
                &host_end,
                "type",
                "veth",
                "peer",
                "name",
                &host.switch_end,
            ])?;
            ip(&["link", "set", &host_end, "netns", &host.netns])?;
            ip(&["link", "set", &host.switch_end, "netns", &lab.switch])?;
            lab.in_switch(&["link", "set", &host.switch_end, "master", "br0"])?;
            lab.in_switch(&["link", "set", &host.switch_end, "up"])?;
            let cidr = format!("{}/24", host.ip);
            ip(&["-n", &host.netns, "addr", "add", &cidr, "dev", &host_end])?;
            ip(&["-n", &host.netns, "link", "set", &host_end, "up"])?;
            ip(&["-n", &host.netns, "link", "set", "lo", "up"])?;
        }
        Ok(lab)
    }

    fn in_switch(&self, args: &[&str]) -> Result<(), String> {
        let mut all = vec!["-n", self.switch.as_str()];
        all.extend_from_slice(args);
        ip(&all)
    }

    /// The host called `name`.
    pub fn host(&self, name: &str) -> &Host {
        self.hosts
            .iter()
            .find(|h| h.name == name)
            .unwrap_or_else(|| panic!("no host {name}"))
    }

    /// Puts the test process on the bridge too, at `.200`; returns its address.
    pub fn join(&mut self) -> Result<String, String> {
        let mine = format!("t{}r", self.id);
        let peer = format!("t{}s", self.id);
        ip(&["link", "add", &mine, "type", "veth", "peer", "name", &peer])?;
        self.joined = Some(mine.clone());
        ip(&["link", "set", &peer, "netns", &self.switch])?;
        self.in_switch(&["link", "set", &peer, "master", "br0"])?;
        self.in_switch(&["link", "set", &peer, "up"])?;
        let addr = format!("{}.200", self.subnet);
        ip(&["addr", "add", &format!("{addr}/24"), "dev", &mine])?;
        ip(&["link", "set", &mine, "up"])?;
        Ok(addr)
    }

    /// A command that runs `program` inside `host`'s namespace.
    pub fn command(&self, host: &str, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.host(host).netns])
            .arg(program);
        c
    }

    /// Takes `host`'s link to the bridge down (`false`) or up (`true`).
    pub fn set_link(&self, host: &str, up: bool) {
        let end = self.host(host).switch_end.clone();
        self.in_switch(&["link", "set", &end, if up { "up" } else { "down" }])
            .unwrap();
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        if let Some(mine) = &self.joined {
            let _ = ip(&["link", "del", mine]);
        }
        for h in &self.hosts {
            let _ = ip(&["netns", "del", &h.netns]);
        }
        let _ = ip(&["netns", "del", &self.switch]);
    }
}
