//! The `zenohd` router's config for one or more rigs, written as commented
//! JSON5 from the rigs' [`Grants`](super::Grants): listen endpoints, TLS
//! files, the user/password dictionary and the default-deny access control.
//! `deploy/zenoh/router.json5` is this module's output for the default rig
//! (a test keeps the two equal); [`check`] reads a config back the way
//! `zenohd` does and refuses a rule that names a key outside the rigs.

use std::fmt::Write as _;
use std::path::PathBuf;

use serde::Serialize;

use super::acl::{self, AccessControl};
use crate::Keys;

/// The router's TLS files (PEM).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TlsFiles {
    /// The certificate authority that signed the router's (and, with
    /// `mutual`, the clients') certificates.
    pub ca: PathBuf,
    pub certificate: PathBuf,
    pub private_key: PathBuf,
    /// Clients must show a certificate signed by `ca` too.
    pub mutual: bool,
}

/// What a router config is made from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RouterOptions {
    /// The rig namespaces the router serves (`paul`, `lab2`, …).
    pub namespaces: Vec<String>,
    /// Where services connect, e.g. `tls/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// TLS for `tls/` endpoints; `None` for a plain-TCP trial.
    pub tls: Option<TlsFiles>,
    /// The `user:password` dictionary.
    pub dictionary_file: PathBuf,
}

/// Where `deploy/` puts things on a rig PC.
pub const ETC_ZENOH: &str = "/etc/paul/zenoh";

impl RouterOptions {
    /// The shipped config: the `paul` rig, TLS on every interface at 7447,
    /// files under [`ETC_ZENOH`] as `deploy/zenoh/make-certs.sh` and
    /// `paulctl router users` make them.
    pub fn shipped() -> Self {
        let etc = PathBuf::from(ETC_ZENOH);
        Self {
            namespaces: vec!["paul".into()],
            listen: vec!["tls/0.0.0.0:7447".into()],
            tls: Some(TlsFiles {
                ca: etc.join("certs/ca.pem"),
                certificate: etc.join("certs/router.pem"),
                private_key: etc.join("certs/router-key.pem"),
                mutual: false,
            }),
            dictionary_file: etc.join("users.txt"),
        }
    }
}

#[derive(Serialize)]
struct Tls<'a> {
    root_ca_certificate: &'a PathBuf,
    listen_certificate: &'a PathBuf,
    listen_private_key: &'a PathBuf,
    enable_mtls: bool,
    close_link_on_expiration: bool,
}

fn js<T: Serialize + ?Sized>(v: &T) -> String {
    serde_json::to_string(v).expect("plain values serialise")
}

/// The router config as commented JSON5.
pub fn render(o: &RouterOptions) -> String {
    let rigs: Vec<Keys> = o.namespaces.iter().map(Keys::new).collect();
    let acl = acl::access_control(&rigs);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "// zenohd (1.10) config for the PAUL rig(s) {}.\n\
         // Made by `paulctl router config{}`: change the command, not this file.\n\
         // Every service of a rig is a client of this router (`[zenoh] mode = \"client\"`\n\
         // and the router's endpoint in `connect`); see deploy/README.md.",
        o.namespaces.join(", "),
        o.namespaces
            .iter()
            .map(|n| format!(" --namespace {n}"))
            .collect::<String>(),
    );
    s.push_str("{\n  mode: \"router\",\n");
    s.push_str("  // Where the rig's services connect.\n");
    let _ = writeln!(s, "  listen: {{ endpoints: {} }},", js(&o.listen));
    s.push_str("  // No multicast: clients name the router's endpoint.\n");
    s.push_str("  scouting: { multicast: { enabled: false } },\n");
    s.push_str("  transport: {\n    auth: {\n");
    s.push_str("      // `user:password` lines, one per user; readable by the router's system user only.\n");
    let _ = writeln!(
        s,
        "      usrpwd: {{ dictionary_file: {} }},\n    }},",
        js(&o.dictionary_file)
    );
    if let Some(t) = &o.tls {
        s.push_str(
            "    // TLS on the `tls/` endpoints: deploy/zenoh/make-certs.sh makes these files.\n",
        );
        s.push_str("    // An expired certificate closes the link (close_link_on_expiration).\n");
        let tls = Tls {
            root_ca_certificate: &t.ca,
            listen_certificate: &t.certificate,
            listen_private_key: &t.private_key,
            enable_mtls: t.mutual,
            close_link_on_expiration: true,
        };
        let _ = writeln!(s, "    link: {{ tls: {} }},", js(&tls));
    }
    s.push_str("  },\n");
    render_acl(&mut s, &acl, &rigs);
    s.push_str("}\n");
    s
}

fn render_acl(s: &mut String, acl: &AccessControl, rigs: &[Keys]) {
    s.push_str("  // Default deny: a user may do what its rules allow and nothing else.\n");
    s.push_str("  // A put is checked coming in from its publisher (ingress) and going out to\n");
    s.push_str("  // each subscriber (egress); a query in and out, and its reply back.\n");
    s.push_str("  access_control: {\n    enabled: true,\n    default_permission: \"deny\",\n");
    s.push_str("    rules: [\n");
    let users: Vec<_> = rigs.iter().flat_map(super::rig_users).collect();
    let mut group = None;
    for rule in &acl.rules {
        let owner = users
            .iter()
            .find(|g| rule.id.starts_with(&format!("{} ", g.user)));
        let this = owner.map(|g| g.user.as_str());
        if group != Some(this) {
            match owner {
                Some(g) => {
                    let _ = writeln!(s, "      // {}: {}.", g.user, g.what);
                }
                None => s.push_str("      // Anyone connected may stop the rig.\n"),
            }
            group = Some(this);
        }
        let _ = writeln!(s, "      {},", js(rule));
    }
    s.push_str("    ],\n    subjects: [\n");
    for subject in &acl.subjects {
        let _ = writeln!(s, "      {},", js(subject));
    }
    s.push_str("    ],\n    policies: [\n");
    for policy in &acl.policies {
        let _ = writeln!(s, "      {},", js(policy));
    }
    s.push_str("    ],\n  },\n");
}

/// Why a router config is refused.
#[derive(Debug, thiserror::Error)]
pub enum RouterConfigError {
    #[error("{0}")]
    Parse(String),
    #[error("the config has no access_control section, or it is not enabled: the rig would be open to anyone")]
    NoAccessControl,
    #[error("access_control.default_permission is \"allow\": set it to \"deny\"")]
    DefaultAllow,
    #[error(
        "access_control rule {rule:?} names {key:?}, outside the rig namespace(s) {namespaces}: \
         keep every rule under `<namespace>/`"
    )]
    OutsideNamespace {
        rule: String,
        key: String,
        namespaces: String,
    },
}

/// Reads a router config as `zenohd` does and checks its access control:
/// enabled, default deny, every rule inside `namespaces`.
#[cfg(feature = "runtime")]
pub fn check(text: &str, namespaces: &[&str]) -> Result<AccessControl, RouterConfigError> {
    let parse = |e: String| RouterConfigError::Parse(crate::one_line(&e));
    let cfg = zenoh::Config::from_json5(text).map_err(|e| parse(e.to_string()))?;
    let json = cfg
        .get_json("access_control")
        .map_err(|_| RouterConfigError::NoAccessControl)?;
    #[derive(serde::Deserialize)]
    struct Enabled {
        enabled: bool,
    }
    let on: Enabled =
        serde_json::from_str(&json).map_err(|e| parse(format!("access_control: {e}")))?;
    if !on.enabled {
        return Err(RouterConfigError::NoAccessControl);
    }
    let acl: AccessControl =
        serde_json::from_str(&json).map_err(|e| parse(format!("access_control: {e}")))?;
    if acl.default_permission != acl::Permission::Deny {
        return Err(RouterConfigError::DefaultAllow);
    }
    if let Some((rule, key)) = acl::keys_outside(&acl, namespaces).first() {
        return Err(RouterConfigError::OutsideNamespace {
            rule: rule.to_string(),
            key: key.to_string(),
            namespaces: namespaces.join(", "),
        });
    }
    Ok(acl)
}

#[cfg(all(test, feature = "runtime"))]
mod tests {
    use super::*;

    fn shipped_file() -> String {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../deploy/zenoh/router.json5");
        std::fs::read_to_string(path).expect("deploy/zenoh/router.json5")
    }

    #[test]
    fn the_shipped_router_config_is_what_the_table_makes() {
        assert!(
            shipped_file() == render(&RouterOptions::shipped()),
            "deploy/zenoh/router.json5 is out of date: run \
             `paulctl router config --out deploy/zenoh/router.json5`"
        );
    }

    #[test]
    fn the_shipped_router_config_reads_as_zenohd_reads_it_and_stays_in_its_namespace() {
        let acl = check(&shipped_file(), &["paul"]).unwrap();
        assert!(acl.rules.len() > 20, "{} rules", acl.rules.len());
    }

    #[test]
    fn a_rule_outside_the_namespace_is_refused_with_its_name() {
        let text = shipped_file().replacen("\"paul/beacon/pose\"", "\"other/beacon/pose\"", 1);
        let err = check(&text, &["paul"]).unwrap_err().to_string();
        assert!(
            err.contains("other/beacon/pose") && err.contains("rule"),
            "{err}"
        );
    }

    #[test]
    fn default_allow_and_a_misspelt_field_are_refused() {
        let allow = shipped_file().replacen(
            "default_permission: \"deny\"",
            "default_permission: \"allow\"",
            1,
        );
        assert!(matches!(
            check(&allow, &["paul"]),
            Err(RouterConfigError::DefaultAllow)
        ));
        let typo = shipped_file().replacen("key_exprs", "key_expr", 1);
        assert!(matches!(
            check(&typo, &["paul"]),
            Err(RouterConfigError::Parse(_))
        ));
    }

    #[test]
    fn two_rigs_in_one_router_each_have_their_users() {
        let mut o = RouterOptions::shipped();
        o.namespaces = vec!["rig-a".into(), "rig-b".into()];
        let text = render(&o);
        let acl = check(&text, &["rig-a", "rig-b"]).unwrap();
        assert!(acl.subjects.iter().any(|s| s.id == "operator@rig-a"));
        assert!(acl.subjects.iter().any(|s| s.id == "operator@rig-b"));
        assert!(check(&text, &["rig-a"]).is_err());
    }
}
