//! The zenoh user and password a process signs in to the router with
//! (DESIGN §12). They come from a `user:password` file named by
//! `--zenoh-credentials FILE`, or from `PAUL_ZENOH_USER` and
//! `PAUL_ZENOH_PASSWORD`, or from a file named by `PAUL_ZENOH_CREDENTIALS`,
//! or from systemd's `LoadCredential=zenoh:…` (`$CREDENTIALS_DIRECTORY/zenoh`),
//! in that order; never from the command line itself, where `ps` would show
//! them. A credentials file that others may read is refused.

use std::fmt;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

/// The environment variables read here.
pub const ENV_USER: &str = "PAUL_ZENOH_USER";
pub const ENV_PASSWORD: &str = "PAUL_ZENOH_PASSWORD";
pub const ENV_FILE: &str = "PAUL_ZENOH_CREDENTIALS";
/// The name of the systemd credential (`LoadCredential=zenoh:/etc/…`).
pub const SYSTEMD_CREDENTIAL: &str = "zenoh";

/// A user and its password.
#[derive(Clone, PartialEq, Eq)]
pub struct Credentials {
    pub user: String,
    pub password: String,
}

impl fmt::Debug for Credentials {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Credentials")
            .field("user", &self.user)
            .field("password", &"…")
            .finish()
    }
}

/// Why the credentials could not be had.
#[derive(Debug, thiserror::Error)]
pub enum CredentialsError {
    #[error("cannot read zenoh credentials {file}: {source}")]
    Read {
        file: PathBuf,
        source: std::io::Error,
    },
    #[error(
        "zenoh credentials {file}: expected one line `user:password`, with neither part empty"
    )]
    Format { file: PathBuf },
    #[error(
        "zenoh credentials {file} may be read by other users (mode {mode:o}): \
         `chmod 600 {file}` and give it to the service's own user"
    )]
    Exposed { file: PathBuf, mode: u32 },
    #[error("{set} is set but {missing} is not: set both, or neither")]
    HalfSet {
        set: &'static str,
        missing: &'static str,
    },
}

/// Reads a `user:password` file, refusing one that group or others may read.
pub fn from_file(file: &Path) -> Result<Credentials, CredentialsError> {
    let read = |source| CredentialsError::Read {
        file: file.to_path_buf(),
        source,
    };
    let mode = std::fs::metadata(file).map_err(read)?.permissions().mode() & 0o777;
    if mode & 0o077 != 0 {
        return Err(CredentialsError::Exposed {
            file: file.to_path_buf(),
            mode,
        });
    }
    let text = std::fs::read_to_string(file).map_err(read)?;
    let format = || CredentialsError::Format {
        file: file.to_path_buf(),
    };
    let line = text
        .lines()
        .find(|l| !l.trim().is_empty())
        .ok_or_else(format)?;
    let (user, password) = line.trim_end().split_once(':').ok_or_else(format)?;
    if user.is_empty() || password.is_empty() {
        return Err(format());
    }
    Ok(Credentials {
        user: user.to_string(),
        password: password.to_string(),
    })
}

/// The credentials to sign in with, if any: `flag` (`--zenoh-credentials`)
/// first, then the environment as `env` reads it.
pub fn resolve(
    flag: Option<&Path>,
    env: impl Fn(&str) -> Option<String>,
) -> Result<Option<Credentials>, CredentialsError> {
    if let Some(file) = flag {
        return from_file(file).map(Some);
    }
    match (env(ENV_USER), env(ENV_PASSWORD)) {
        (Some(user), Some(password)) => return Ok(Some(Credentials { user, password })),
        (Some(_), None) => {
            return Err(CredentialsError::HalfSet {
                set: ENV_USER,
                missing: ENV_PASSWORD,
            })
        }
        (None, Some(_)) => {
            return Err(CredentialsError::HalfSet {
                set: ENV_PASSWORD,
                missing: ENV_USER,
            })
        }
        (None, None) => {}
    }
    if let Some(file) = env(ENV_FILE) {
        return from_file(Path::new(&file)).map(Some);
    }
    if let Some(dir) = env("CREDENTIALS_DIRECTORY") {
        // The units' `SetCredential=zenoh:` fallback is an empty file: no
        // router on this rig, no sign-in.
        let file = Path::new(&dir).join(SYSTEMD_CREDENTIAL);
        if std::fs::metadata(&file).is_ok_and(|m| m.len() > 0) {
            return from_file(&file).map(Some);
        }
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file_with(text: &str, mode: u32) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("cred");
        std::fs::write(&f, text).unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(mode)).unwrap();
        (dir, f)
    }

    #[test]
    fn a_private_file_gives_user_and_password() {
        let (_d, f) = file_with("operator@paul:s3cr:et\n", 0o600);
        let c = resolve(Some(&f), |_| None).unwrap().unwrap();
        assert_eq!(c.user, "operator@paul");
        assert_eq!(c.password, "s3cr:et");
        assert!(
            !format!("{c:?}").contains("s3cr"),
            "Debug hides the password"
        );
    }

    #[test]
    fn a_file_others_may_read_is_refused_with_the_fix() {
        let (_d, f) = file_with("u:p\n", 0o644);
        let err = from_file(&f).unwrap_err().to_string();
        assert!(err.contains("chmod 600") && err.contains("644"), "{err}");
    }

    #[test]
    fn a_malformed_file_is_named() {
        let (_d, f) = file_with("no colon here\n", 0o600);
        let err = from_file(&f).unwrap_err().to_string();
        assert!(err.contains("user:password"), "{err}");
    }

    #[test]
    fn the_environment_is_read_in_order_and_half_a_pair_is_an_error() {
        let env = |k: &str| match k {
            ENV_USER => Some("viewer@paul".to_string()),
            ENV_PASSWORD => Some("pw".to_string()),
            _ => None,
        };
        let c = resolve(None, env).unwrap().unwrap();
        assert_eq!(c.user, "viewer@paul");
        let half = resolve(None, |k| (k == ENV_USER).then(|| "u".to_string()));
        assert!(half.unwrap_err().to_string().contains(ENV_PASSWORD));
        assert!(resolve(None, |_| None).unwrap().is_none());
    }

    #[test]
    fn systemd_credentials_are_found() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join(SYSTEMD_CREDENTIAL);
        std::fs::write(&f, "valves@paul:pw").unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o400)).unwrap();
        let d = dir.path().to_string_lossy().to_string();
        let c = resolve(None, |k| (k == "CREDENTIALS_DIRECTORY").then(|| d.clone()))
            .unwrap()
            .unwrap();
        assert_eq!(c.user, "valves@paul");
        std::fs::write(&f, "").unwrap();
        let none = resolve(None, |k| (k == "CREDENTIALS_DIRECTORY").then(|| d.clone()));
        assert!(none.unwrap().is_none(), "the empty fallback is no sign-in");
    }
}
