//! The serial driver: one thread that owns the port, runs the [`Link`] and
//! the [`Executor`], re-opens the port with back-off after an unplug, and
//! talks to the async side through a request channel and a state watch.
//!
//! The port is never opened at 1200 baud: [`Baud`] cannot hold that value
//! (opening and closing a Due's programming port at 1200 baud erases it).
//!
//! The thread runs at real-time priority when the system allows it
//! ([`raise_thread_priority`]), and never waits on the port (see
//! `Loop::wait_and_read`): it sends the heartbeat the bench vents without,
//! and beside a busy CPU its loop was measured stalled for up to 1.5 s.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::os::fd::{AsFd, AsRawFd, BorrowedFd, OwnedFd};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nix::fcntl::{Flock, FlockArg};
use nix::poll::{PollFd, PollFlags};
use paul_common::msg::ValveCommand;
pub use paul_protocol::Baud;
use serialport::{ClearBuffer, SerialPort, TTYPort};
use tokio::sync::{oneshot, watch};

use crate::exec::{Executor, JobId, JobResult};
use crate::link::{BenchView, Link, LinkConfig};
use crate::policy::Policy;

/// Why the port could not be used.
#[derive(Debug, thiserror::Error)]
pub enum PortError {
    #[error("cannot open {port}: {source}")]
    Open {
        port: PathBuf,
        source: serialport::Error,
    },
    #[error("{port} is in use by another process (another paul-valves?): stop it first")]
    Busy { port: PathBuf },
}

/// The bench's open port and the advisory lock that keeps a second gateway
/// off it (dropped together: the port closes, then the lock goes).
pub struct BenchPort {
    port: TTYPort,
    _lock: Flock<OwnedFd>,
}

/// Opens the bench's port: raw, 8N1, exclusive to this process (an advisory
/// lock that dies with the process, so a killed gateway's successor can open
/// it), stale input discarded.
pub fn open_port(path: &Path, baud: Baud) -> Result<BenchPort, PortError> {
    let open_err = |source| PortError::Open {
        port: path.to_path_buf(),
        source,
    };
    let mut port = serialport::new(path.to_string_lossy(), baud.get())
        .timeout(Duration::from_millis(20))
        .exclusive(false)
        .open_native()
        .map_err(open_err)?;
    let busy = || PortError::Busy {
        port: path.to_path_buf(),
    };
    // SAFETY: the descriptor belongs to `port`, alive for this borrow.
    let fd = unsafe { BorrowedFd::borrow_raw(port.as_raw_fd()) };
    // flock(2) locks the open file description, which the duplicate shares.
    let dup = fd.try_clone_to_owned().map_err(|_| busy())?;
    let lock = Flock::lock(dup, FlockArg::LockExclusiveNonblock).map_err(|_| busy())?;
    let _ = port.write_data_terminal_ready(true);
    port.clear(ClearBuffer::Input).map_err(open_err)?;
    Ok(BenchPort { port, _lock: lock })
}

/// The serial thread's real-time priority (`SCHED_FIFO`, 1–99): above every
/// ordinary thread, so no load on the machine holds back a heartbeat. The
/// thread sleeps between looks at the port and takes little CPU.
pub const SERIAL_RT_PRIORITY: i32 = 20;

/// The nice value the serial thread asks for when real-time scheduling is
/// not allowed.
pub const SERIAL_NICE: i32 = -10;

/// The scheduling the serial thread got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Priority {
    /// `SCHED_FIFO` at this priority.
    RealTime(i32),
    /// Ordinary scheduling at this nice value.
    Nice(i32),
    /// Ordinary scheduling, unchanged.
    Normal,
}

/// Raises the calling thread's scheduling as far as the system allows:
/// [`SERIAL_RT_PRIORITY`] under `SCHED_FIFO` (root, `CAP_SYS_NICE` or an
/// `RLIMIT_RTPRIO`), else nice [`SERIAL_NICE`], else nothing.
pub fn raise_thread_priority() -> Priority {
    use nix::libc;
    let param = libc::sched_param {
        sched_priority: SERIAL_RT_PRIORITY,
    };
    // SAFETY: a syscall on the calling thread (pid 0 is the caller on Linux)
    // with a valid, initialised parameter block that outlives the call.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        return Priority::RealTime(SERIAL_RT_PRIORITY);
    }
    let tid = nix::unistd::gettid().as_raw() as libc::id_t;
    // SAFETY: a syscall with plain integer arguments; `tid` is this thread.
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, tid, SERIAL_NICE) } == 0 {
        return Priority::Nice(SERIAL_NICE);
    }
    Priority::Normal
}

/// What the driver needs.
#[derive(Debug, Clone)]
pub struct DriverConfig {
    pub port: PathBuf,
    pub baud: Baud,
    pub link: LinkConfig,
    pub policy: Policy,
}

/// A request for the driver.
pub enum Request {
    Command(ValveCommand, oneshot::Sender<JobResult>),
    EStop,
    /// Vent and stop.
    Shutdown,
}

/// What the driver publishes after every loop.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Snapshot {
    pub view: BenchView,
    /// Inflation times the arm is at, per channel.
    pub nominal: Vec<f64>,
    pub port: PathBuf,
    /// Times the port was re-opened after losing it.
    pub reconnects: u64,
    pub budget_ms: f64,
    pub channels: usize,
}

/// The running driver.
pub struct Driver {
    tx: mpsc::Sender<Request>,
    wake: UnixStream,
    state: watch::Receiver<Snapshot>,
    thread: Option<JoinHandle<()>>,
}

impl Driver {
    /// Starts the driver thread.
    pub fn spawn(cfg: DriverConfig) -> std::io::Result<Driver> {
        let (tx, rx) = mpsc::channel();
        let (wake, wake_rx) = UnixStream::pair()?;
        wake.set_nonblocking(true)?;
        wake_rx.set_nonblocking(true)?;
        let (state_tx, state) = watch::channel(Snapshot::default());
        let thread = std::thread::Builder::new()
            .name("paul-valves-serial".into())
            .spawn(move || {
                match raise_thread_priority() {
                    Priority::RealTime(p) => {
                        tracing::info!("serial thread at real-time priority {p} (SCHED_FIFO)")
                    }
                    Priority::Nice(n) => tracing::warn!(
                        "serial thread at nice {n}: no right to real-time scheduling \
                         (grant CAP_SYS_NICE or LimitRTPRIO={SERIAL_RT_PRIORITY}); a loaded \
                         machine may delay the heartbeat"
                    ),
                    Priority::Normal => tracing::warn!(
                        "serial thread at normal priority: no right to raise it (grant \
                         CAP_SYS_NICE or LimitRTPRIO={SERIAL_RT_PRIORITY}); a loaded machine \
                         may delay the heartbeat"
                    ),
                }
                Loop::new(cfg, rx, wake_rx, state_tx).run()
            })?;
        Ok(Driver {
            tx,
            wake,
            state,
            thread: Some(thread),
        })
    }

    /// Hands a request to the driver thread.
    pub fn send(&self, r: Request) {
        let _ = self.tx.send(r);
        let _ = (&self.wake).write(&[1]);
    }

    /// Runs a command; resolves when the bench has finished it.
    pub async fn command(&self, cmd: ValveCommand) -> Option<JobResult> {
        let (tx, rx) = oneshot::channel();
        self.send(Request::Command(cmd, tx));
        rx.await.ok()
    }

    /// The driver's state, updated after every loop.
    pub fn state(&self) -> watch::Receiver<Snapshot> {
        self.state.clone()
    }

    /// Vents, stops the thread and waits for it (blocking, at most ~1 s).
    pub fn shutdown(mut self) {
        self.send(Request::Shutdown);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if self.thread.is_some() {
            self.send(Request::Shutdown);
        }
    }
}

struct Loop {
    cfg: DriverConfig,
    rx: mpsc::Receiver<Request>,
    wake: UnixStream,
    state: watch::Sender<Snapshot>,
    link: Link,
    exec: Executor,
    port: Option<BenchPort>,
    replies: BTreeMap<JobId, oneshot::Sender<JobResult>>,
    next_job: JobId,
    start: Instant,
    next_open: u64,
    backoff: u64,
    opened_once: bool,
    reconnects: u64,
    /// Longest wait for a request between two looks at the port, ms: at
    /// most the heartbeat period, so a beat is never late by the wait.
    wait_ms: u8,
}

/// Most buffers read from the port before the timers run again.
const MAX_READS_PER_WAKE: usize = 64;

const MIN_BACKOFF_MS: u64 = 50;
const MAX_BACKOFF_MS: u64 = 2000;

impl Loop {
    fn new(
        cfg: DriverConfig,
        rx: mpsc::Receiver<Request>,
        wake: UnixStream,
        state: watch::Sender<Snapshot>,
    ) -> Self {
        let seed = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.subsec_nanos())
            .unwrap_or(1);
        let first_seq = (seed ^ (seed >> 16) ^ std::process::id()) as u16;
        let link = Link::new(cfg.link.clone(), first_seq);
        let wait_ms = cfg.link.heartbeat_ms.clamp(1, 5) as u8;
        let exec = Executor::new(cfg.policy.clone(), cfg.port.display().to_string());
        Loop {
            cfg,
            rx,
            wake,
            state,
            link,
            exec,
            port: None,
            replies: BTreeMap::new(),
            next_job: 1,
            start: Instant::now(),
            next_open: 0,
            backoff: MIN_BACKOFF_MS,
            opened_once: false,
            reconnects: 0,
            wait_ms,
        }
    }

    fn now(&self) -> u64 {
        self.start.elapsed().as_millis() as u64
    }

    fn run(&mut self) {
        let mut buf = [0u8; 1024];
        loop {
            let now = self.now();
            if self.handle_requests(now) {
                self.stop();
                return;
            }
            if self.port.is_none() && now >= self.next_open {
                self.try_open(now);
            }
            if self.port.is_some() && !self.link.poll(now) {
                self.close(&format!(
                    "no answer from the bench for {} ms",
                    self.link.config().silence_ms
                ));
            }
            self.settle(now);
            self.wait_and_read(&mut buf);
        }
    }

    /// Events → executor → replies, bytes out, state published.
    fn settle(&mut self, now: u64) {
        for _ in 0..4 {
            let events = self.link.take_events();
            if events.is_empty() {
                break;
            }
            self.exec.on_events(events, &mut self.link, now);
        }
        self.flush();
        self.publish();
        for (id, result) in self.exec.take_finished() {
            if let Some(tx) = self.replies.remove(&id) {
                let _ = tx.send(result);
            }
        }
    }

    fn handle_requests(&mut self, now: u64) -> bool {
        let mut drain = [0u8; 64];
        while matches!((&self.wake).read(&mut drain), Ok(n) if n > 0) {}
        while let Ok(r) = self.rx.try_recv() {
            match r {
                Request::Command(cmd, reply) => {
                    let id = self.next_job;
                    self.next_job += 1;
                    self.replies.insert(id, reply);
                    self.exec.submit(id, cmd, &mut self.link, now);
                }
                Request::EStop => self.exec.estop(&mut self.link, now),
                Request::Shutdown => return true,
            }
        }
        false
    }

    /// Vents the bench (best effort) and closes the port.
    fn stop(&mut self) {
        if self.port.is_some() && self.link.is_ready() {
            let now = self.now();
            self.exec
                .submit(0, ValveCommand::VentAll, &mut self.link, now);
            let deadline = Instant::now() + Duration::from_millis(300);
            let mut buf = [0u8; 256];
            while Instant::now() < deadline && !self.exec.is_idle() {
                let now = self.now();
                self.link.poll(now);
                self.settle(now);
                self.wait_and_read(&mut buf);
            }
        }
        self.close("the gateway stopped");
        self.settle(self.now());
    }

    fn try_open(&mut self, now: u64) {
        match open_port(&self.cfg.port, self.cfg.baud) {
            Ok(p) => {
                tracing::info!(port = %self.cfg.port.display(), "bench port open");
                if self.opened_once {
                    self.reconnects += 1;
                }
                self.opened_once = true;
                self.port = Some(p);
                self.backoff = MIN_BACKOFF_MS;
                self.link.opened(now);
            }
            Err(e) => {
                self.link
                    .note_problem(format!("{e}; retrying every {} ms", self.backoff));
                self.next_open = now + self.backoff;
                self.backoff = (self.backoff * 2).min(MAX_BACKOFF_MS);
            }
        }
    }

    fn close(&mut self, why: &str) {
        if self.port.take().is_some() {
            tracing::warn!(port = %self.cfg.port.display(), "bench link lost: {why}");
            self.link.closed(why);
            self.next_open = self.now() + MIN_BACKOFF_MS;
        }
    }

    fn flush(&mut self) {
        let bytes = self.link.take_tx();
        if bytes.is_empty() {
            return;
        }
        let Some(BenchPort { port, .. }) = &mut self.port else {
            return;
        };
        let r = port.write_all(&bytes).and_then(|_| port.flush());
        match r {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {
                tracing::warn!("serial write timed out; {} bytes dropped", bytes.len());
            }
            Err(e) => self.close(&format!("write failed: {e}")),
        }
    }

    fn publish(&mut self) {
        let snap = Snapshot {
            view: self.link.view().clone(),
            nominal: self.exec.nominal().to_vec(),
            port: self.cfg.port.clone(),
            reconnects: self.reconnects,
            budget_ms: self.cfg.policy.safety.budget_ms,
            channels: self.cfg.policy.channels(),
        };
        self.state.send_if_modified(|old| {
            if *old == snap {
                false
            } else {
                *old = snap;
                true
            }
        });
    }

    /// Waits up to [`Loop::wait_ms`] for a request, then reads everything
    /// the bench sent (up to [`MAX_READS_PER_WAKE`] buffers), so the link's
    /// timers run on the bench's latest news: after a stall the bench's
    /// answers are in the port already, and a resend or a silence judged
    /// before reading them would be judged on stale news.
    ///
    /// The port itself is never polled, nor read for more than it holds: a
    /// tty poll or read that finds its buffer short waits for the kernel
    /// worker that hands a tty its received bytes, an ordinary-priority
    /// worker that a loaded machine was measured holding back for up to
    /// seconds, and the serial thread and its heartbeat would wait as long
    /// whatever their own priority. Asking how many bytes wait (`FIONREAD`)
    /// never waits; a port gone (unplugged, hung up) fails it.
    fn wait_and_read(&mut self, buf: &mut [u8]) {
        let mut fds = [PollFd::new(self.wake.as_fd(), PollFlags::POLLIN)];
        let _ = nix::poll::poll(&mut fds, self.wait_ms);
        for _ in 0..MAX_READS_PER_WAKE {
            let Some(BenchPort { port, .. }) = &mut self.port else {
                return;
            };
            let waiting = match port.bytes_to_read() {
                Ok(n) => n as usize,
                Err(e) => {
                    return self.close(&format!("the port failed ({e}): the bench was unplugged?"))
                }
            };
            if waiting == 0 {
                return;
            }
            let want = waiting.min(buf.len());
            let r = port.read(&mut buf[..want]);
            let now = self.now();
            match r {
                Ok(0) => return self.close("end of file: the bench was unplugged"),
                Ok(n) => self.link.on_bytes(&buf[..n], now),
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    return
                }
                Err(e) => {
                    return self.close(&format!("read failed ({e}): the bench was unplugged?"))
                }
            }
        }
    }
}
