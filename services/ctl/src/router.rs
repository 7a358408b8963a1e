//! `paulctl router`: the `zenohd` router's files. `config` writes the
//! router config (access control from the rigs' user table,
//! `paul_common::access`), `passwords` makes every user's password (the
//! router's dictionary and one private credentials file per user), `check`
//! reads a config as `zenohd` does and refuses open or out-of-namespace
//! rules, `users` prints what each user may do.

use std::io::Write as _;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use paul_common::access::router::{self, RouterOptions, TlsFiles};
use paul_common::access::{self, Grants};
use paul_common::Keys;
use rand::Rng as _;

/// The router's files: its config, its users, a check.
#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    #[command(subcommand)]
    pub cmd: RouterCmd,
}

#[derive(Debug, clap::Subcommand)]
pub enum RouterCmd {
    /// Write the router config (JSON5, commented): listen endpoints, TLS
    /// files, the password dictionary and default-deny access control for
    /// every user of the rigs named. Without options: deploy/zenoh/router.json5.
    Config {
        #[command(flatten)]
        rigs: Rigs,
        /// Where services connect (repeatable), e.g. tls/0.0.0.0:7447.
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Folder of ca.pem, router.pem and router-key.pem (deploy/zenoh/make-certs.sh).
        #[arg(long, value_name = "DIR")]
        certs: Option<PathBuf>,
        /// Plain TCP, no TLS (a trial on one machine only).
        #[arg(long, conflicts_with_all = ["certs", "mtls"])]
        no_tls: bool,
        /// Mutual TLS: clients must show a certificate signed by the CA too.
        #[arg(long)]
        mtls: bool,
        /// The `user:password` dictionary the router reads.
        #[arg(long, value_name = "FILE")]
        dictionary: Option<PathBuf>,
        /// Write here instead of standard output.
        #[arg(long, short, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Make a random password for every user of the rigs named (or the
    /// `--user` given): DIR/users.txt for the router, DIR/<user>.cred for
    /// each user, all mode 600. An existing user keeps its password.
    Passwords {
        #[command(flatten)]
        rigs: Rigs,
        /// Only this user (repeatable), e.g. a second operator `alice@paul`
        /// (give it a rule in the router config too).
        #[arg(long)]
        user: Vec<String>,
        /// Folder to write into (default /etc/paul/zenoh).
        #[arg(long, value_name = "DIR")]
        dir: Option<PathBuf>,
    },
    /// Check a router config: it reads as zenohd reads it, access control is
    /// on and default deny, and no rule names a key outside the rigs.
    Check {
        /// The router config to check (json5, as `paulctl router config` writes it).
        file: PathBuf,
        #[command(flatten)]
        rigs: Rigs,
    },
    /// Print what each user of a rig may do.
    Users {
        #[command(flatten)]
        rigs: Rigs,
    },
}

/// The rig namespaces a router serves.
#[derive(Debug, Clone, clap::Args)]
pub struct Rigs {
    /// A rig namespace the router serves (repeatable; default paul).
    #[arg(long = "namespace", value_name = "NS")]
    pub namespaces: Vec<String>,
}

impl Rigs {
    fn names(&self) -> Vec<String> {
        if self.namespaces.is_empty() {
            vec!["paul".into()]
        } else {
            self.namespaces.clone()
        }
    }
}

/// Runs one `paulctl router` command.
pub fn run(args: RouterArgs) -> anyhow::Result<()> {
    match args.cmd {
        RouterCmd::Config {
            rigs,
            listen,
            certs,
            no_tls,
            mtls,
            dictionary,
            out,
        } => {
            let mut o = RouterOptions::shipped();
            o.namespaces = rigs.names();
            if !listen.is_empty() {
                o.listen = listen;
            } else if no_tls {
                o.listen = vec!["tcp/0.0.0.0:7447".into()];
            }
            if no_tls {
                o.tls = None;
            } else if let Some(t) = o.tls.as_mut() {
                if let Some(dir) = certs {
                    *t = TlsFiles {
                        ca: dir.join("ca.pem"),
                        certificate: dir.join("router.pem"),
                        private_key: dir.join("router-key.pem"),
                        mutual: mtls,
                    };
                }
                t.mutual = mtls;
            }
            if let Some(d) = dictionary {
                o.dictionary_file = d;
            }
            let text = router::render(&o);
            match out {
                Some(f) => {
                    std::fs::write(&f, text).with_context(|| format!("writing {}", f.display()))?
                }
                None => print!("{text}"),
            }
        }
        RouterCmd::Passwords { rigs, user, dir } => {
            let dir = dir.unwrap_or_else(|| PathBuf::from(router::ETC_ZENOH));
            let users = if user.is_empty() {
                rigs.names()
                    .iter()
                    .flat_map(|ns| access::rig_users(&Keys::new(ns)))
                    .map(|g| g.user)
                    .collect()
            } else {
                user
            };
            let made = make_users(&dir, &users)?;
            println!(
                "{}: {} users ({} new); one `user:password` file each beside it",
                dir.join(USERS_FILE).display(),
                users.len(),
                made
            );
        }
        RouterCmd::Check { file, rigs } => {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let names = rigs.names();
            let ns: Vec<&str> = names.iter().map(String::as_str).collect();
            let acl = router::check(&text, &ns).with_context(|| format!("{}", file.display()))?;
            println!(
                "{}: ok ({} rules, {} subjects, default deny, all inside {})",
                file.display(),
                acl.rules.len(),
                acl.subjects.len(),
                ns.join(", ")
            );
        }
        RouterCmd::Users { rigs } => {
            for ns in rigs.names() {
                for g in access::rig_users(&Keys::new(&ns)) {
                    print!("{}", describe(&g));
                }
            }
        }
    }
    Ok(())
}

/// The router's dictionary file in the users folder.
pub const USERS_FILE: &str = "users.txt";

/// Adds a random password for each user not yet in `dir`'s dictionary;
/// returns how many were new.
pub fn make_users(dir: &Path, users: &[String]) -> anyhow::Result<usize> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let dict = dir.join(USERS_FILE);
    let mut lines: Vec<String> = match std::fs::read_to_string(&dict) {
        Ok(t) => t.lines().map(str::to_string).collect(),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
        Err(e) => return Err(e).with_context(|| format!("reading {}", dict.display())),
    };
    let mut made = 0;
    for user in users {
        anyhow::ensure!(
            !user.is_empty() && !user.contains(':') && !user.contains(char::is_whitespace),
            "user name {user:?}: no colon or space allowed"
        );
        let known = lines
            .iter()
            .find_map(|l| l.strip_prefix(&format!("{user}:")).map(str::to_string));
        let password = match known {
            Some(p) => p,
            None => {
                made += 1;
                let p = random_password();
                lines.push(format!("{user}:{p}"));
                p
            }
        };
        write_private(
            &dir.join(format!("{user}.cred")),
            &format!("{user}:{password}\n"),
        )?;
    }
    write_private(&dict, &(lines.join("\n") + "\n"))?;
    Ok(made)
}

fn random_password() -> String {
    const ALPHABET: &[u8] = b"ABCDEFGHJKLMNPQRSTUVWXYZabcdefghijkmnopqrstuvwxyz23456789";
    let mut rng = rand::thread_rng();
    (0..24)
        .map(|_| ALPHABET[rng.gen_range(0..ALPHABET.len())] as char)
        .collect()
}

/// Writes a file only its owner may read (mode 600, also when it existed).
fn write_private(path: &Path, text: &str) -> anyhow::Result<()> {
    let ctx = || format!("writing {}", path.display());
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .mode(0o600)
        .open(path)
        .with_context(ctx)?;
    use std::os::unix::fs::PermissionsExt as _;
    f.set_permissions(std::fs::Permissions::from_mode(0o600))
        .with_context(ctx)?;
    f.write_all(text.as_bytes()).with_context(ctx)
}

/// One user's grants, as lines for a person.
pub fn describe(g: &Grants) -> String {
    let list = |v: &[String]| {
        if v.is_empty() {
            "-".to_string()
        } else {
            v.join(" ")
        }
    };
    format!(
        "{}: {}\n  publishes: {}\n  subscribes: {}\n  queries: {}\n  answers: {}\n",
        g.user,
        g.what,
        list(&g.publish),
        list(&g.subscribe),
        list(&g.query),
        list(&g.answer),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::fs::PermissionsExt as _;

    #[test]
    fn users_get_private_files_and_keep_their_passwords() {
        let dir = tempfile::tempdir().unwrap();
        let users = vec!["operator@paul".to_string(), "viewer@paul".to_string()];
        assert_eq!(make_users(dir.path(), &users).unwrap(), 2);
        let dict = std::fs::read_to_string(dir.path().join(USERS_FILE)).unwrap();
        assert_eq!(dict.lines().count(), 2);
        let cred = dir.path().join("operator@paul.cred");
        let mode = std::fs::metadata(&cred).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o600);
        let c = paul_common::credentials::from_file(&cred).unwrap();
        assert!(dict.contains(&format!("{}:{}", c.user, c.password)));
        // Again: nothing new, the same password.
        assert_eq!(make_users(dir.path(), &users).unwrap(), 0);
        let again = paul_common::credentials::from_file(&cred).unwrap();
        assert_eq!(again.password, c.password);
        assert!(make_users(dir.path(), &["bad:name".to_string()]).is_err());
    }
}
