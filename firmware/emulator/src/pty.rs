//! A pseudo-terminal standing in for the bench's USB serial port, reached
//! through a stable symlink (as a udev rule gives a real board).
//!
//! The emulator keeps the master side and also holds the slave open itself,
//! so the pty survives the gateway closing and re-opening it. Dropping a
//! [`Pty`] is an unplug: the gateway's reads fail, the symlink is gone until
//! the next [`Pty::open`]. Creating ptys is serialised by a global lock (the
//! C library's pty calls are not all thread-safe).

use std::fs::File;
use std::io::{self, Read, Write};
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::poll::{ppoll, PollFd, PollFlags};
use nix::sys::termios::{self, SetArg};
use nix::sys::time::TimeSpec;

static PTY_LOCK: Mutex<()> = Mutex::new(());

/// Why the pty could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PtyError {
    #[error("cannot open a pseudo-terminal: {0}")]
    Open(nix::Error),
    #[error("cannot set up the pseudo-terminal {path}: {source}")]
    Setup { path: PathBuf, source: nix::Error },
    #[error("cannot create the symlink {link} -> {target}: {source}; check that its folder exists and is writable")]
    Link {
        link: PathBuf,
        target: PathBuf,
        source: io::Error,
    },
}

/// One plugged-in pty: the master (the bench's end) and the slave path.
pub struct Pty {
    master: File,
    _slave: OwnedFd,
    slave_path: PathBuf,
    link: Option<PathBuf>,
}

impl Pty {
    /// Opens a new raw pty; with `link`, points that symlink at its slave
    /// (atomically replacing whatever was there).
    pub fn open(link: Option<&Path>) -> Result<Pty, PtyError> {
        let (master, slave, slave_path) = {
            let _guard = PTY_LOCK.lock().unwrap_or_else(|e| e.into_inner());
            let r = nix::pty::openpty(None, None).map_err(PtyError::Open)?;
            let path = nix::unistd::ttyname(&r.slave).map_err(PtyError::Open)?;
            (r.master, r.slave, path)
        };
        let setup = |source| PtyError::Setup {
            path: slave_path.clone(),
            source,
        };
        let mut t = termios::tcgetattr(&slave).map_err(setup)?;
        termios::cfmakeraw(&mut t);
        termios::tcsetattr(&slave, SetArg::TCSANOW, &t).map_err(setup)?;
        let flags = fcntl(master.as_raw_fd(), FcntlArg::F_GETFL).map_err(setup)?;
        let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
        fcntl(master.as_raw_fd(), FcntlArg::F_SETFL(flags)).map_err(setup)?;
        if let Some(link) = link {
            make_link(link, &slave_path)?;
        }
        Ok(Pty {
            master: File::from(master),
            _slave: slave,
            slave_path,
            link: link.map(Path::to_path_buf),
        })
    }

    /// The slave device (`/dev/pts/N`), what a serial client opens.
    pub fn slave_path(&self) -> &Path {
        &self.slave_path
    }

    /// Bytes the host wrote that can be read now, without waiting.
    pub fn available(&self) -> usize {
        let mut n: nix::libc::c_int = 0;
        // SAFETY: FIONREAD on our own open descriptor writes one c_int into
        // `n`, which outlives the call.
        let r = unsafe { nix::libc::ioctl(self.master.as_raw_fd(), nix::libc::FIONREAD, &mut n) };
        if r == 0 {
            usize::try_from(n).unwrap_or(0)
        } else {
            0
        }
    }

    /// Reads what is there without waiting; `Ok(0)` when nothing is. Never
    /// asks for more than [`Pty::available`]: a tty read that finds its
    /// buffer short waits, even non-blocking, for the kernel worker that
    /// moves bytes between the pty's ends, and on a loaded machine that
    /// worker was measured seconds late.
    pub fn read_available(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.available().min(buf.len());
        if n == 0 {
            return Ok(0);
        }
        match self.master.read(&mut buf[..n]) {
            Ok(n) => Ok(n),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => Ok(0),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(0),
            Err(e) => Err(e),
        }
    }

    /// Writes as much of `bytes` as the pty takes without blocking; returns
    /// how many it took (the rest is the caller's to drop).
    pub fn write_available(&mut self, bytes: &[u8]) -> io::Result<usize> {
        let mut done = 0;
        while done < bytes.len() {
            match self.master.write(&bytes[done..]) {
                Ok(0) => break,
                Ok(n) => done += n,
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            }
        }
        Ok(done)
    }

    /// Waits until the master is readable or `timeout` passes (a poll that
    /// finds nothing also waits for the kernel worker that moves bytes
    /// between the pty's ends: see [`Pty::read_available`]).
    pub fn wait_readable(&self, timeout: Duration) {
        let mut fds = [PollFd::new(self.master.as_fd(), PollFlags::POLLIN)];
        let _ = ppoll(&mut fds, Some(TimeSpec::from_duration(timeout)), None);
    }
}

impl Drop for Pty {
    fn drop(&mut self) {
        if let Some(link) = &self.link {
            // Only remove the link if it still points at this pty.
            if std::fs::read_link(link).ok().as_deref() == Some(self.slave_path.as_path()) {
                let _ = std::fs::remove_file(link);
            }
        }
    }
}

/// Points `link` at `target`, replacing an existing link atomically.
fn make_link(link: &Path, target: &Path) -> Result<(), PtyError> {
    let err = |source| PtyError::Link {
        link: link.to_path_buf(),
        target: target.to_path_buf(),
        source,
    };
    let name = link
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "bench".into());
    let tmp = link.with_file_name(format!(".{name}.{}.tmp", std::process::id()));
    let _ = std::fs::remove_file(&tmp);
    std::os::unix::fs::symlink(target, &tmp).map_err(err)?;
    std::fs::rename(&tmp, link).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        err(e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bytes_cross_the_pty_and_the_link_follows_it() {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("bench");
        let mut pty = Pty::open(Some(&link)).unwrap();
        assert_eq!(std::fs::read_link(&link).unwrap(), pty.slave_path());
        let mut client = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open(&link)
            .unwrap();
        client.write_all(b"\x01\x02\x00").unwrap();
        let mut buf = [0u8; 16];
        let mut got = Vec::new();
        for _ in 0..100 {
            pty.wait_readable(Duration::from_millis(10));
            let n = pty.read_available(&mut buf).unwrap();
            got.extend_from_slice(&buf[..n]);
            if got.len() >= 3 {
                break;
            }
        }
        assert_eq!(got, b"\x01\x02\x00");
        assert_eq!(pty.write_available(b"\x05\x00").unwrap(), 2);
        let mut back = [0u8; 2];
        client.read_exact(&mut back).unwrap();
        assert_eq!(&back, b"\x05\x00");
        let first = pty.slave_path().to_path_buf();
        drop(pty);
        assert!(
            std::fs::symlink_metadata(&link).is_err(),
            "unplug removes the link"
        );
        // The client's next read sees the unplug (EOF or an error).
        let r = client.read(&mut buf);
        assert!(matches!(r, Ok(0) | Err(_)), "{r:?}");
        let again = Pty::open(Some(&link)).unwrap();
        assert_eq!(std::fs::read_link(&link).unwrap(), again.slave_path());
        let _ = first;
    }
}
