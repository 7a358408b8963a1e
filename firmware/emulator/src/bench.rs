//! The emulated bench: [`paul_logic::Controller`] behind a pseudo-terminal on
//! a 1 kHz simulated clock, driving a [`Plant`].
//!
//! One thread runs the bench loop: read what the host wrote, tick the
//! controller once per simulated millisecond (ticks come from the monotonic
//! clock, so they are exact however late the thread wakes), hand the outputs
//! to the plant, and write the controller's frames back. The [`EmulatedBench`]
//! handle controls it (unplug, replug, line noise, e-stop input, reboot) and
//! reads its [`Snapshot`].

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use paul_logic::{Config, Controller};
use paul_protocol::{ChannelMode, Limits, State, MAX_CHANNELS, MAX_ENCODED_LEN};

use crate::clock::SimClock;
use crate::corrupt::Corruptor;
use crate::plant::{Outputs, Plant};
use crate::pty::{Pty, PtyError};

/// How to start an emulated bench.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// A stable symlink to the pty's slave (what the gateway's `valves.port`
    /// names); re-pointed at every replug.
    pub link: Option<PathBuf>,
    /// Simulated seconds per real second (1.0: real time).
    pub time_scale: f64,
    /// The controller's configuration (channels, limits, state period).
    pub controller: Config,
    /// Fraction of bytes corrupted in each direction (0.0 for a clean line).
    pub corrupt_rate: f64,
    /// Seed of the line noise.
    pub seed: u64,
}

impl Default for BenchOptions {
    /// PAUL's 9 channels, default limits, a state report every 100 ms, empty
    /// bladders at boot, real time, a clean line, no symlink.
    fn default() -> Self {
        BenchOptions {
            link: None,
            time_scale: 1.0,
            controller: Config {
                channels: 9,
                limits: Limits::default(),
                assume_full_at_boot: false,
                ..Config::default()
            },
            corrupt_rate: 0.0,
            seed: 1,
        }
    }
}

/// Why the bench could not start or be replugged.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    #[error(transparent)]
    Pty(#[from] PtyError),
    #[error("invalid bench configuration: {0}")]
    Config(#[from] paul_logic::ConfigError),
    #[error("time scale must be a positive finite number, got {0}")]
    TimeScale(f64),
    #[error("the bench thread has stopped")]
    Stopped,
    #[error("cannot start the bench thread: {0}")]
    Thread(std::io::Error),
}

/// Byte counts of the emulated serial line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LineStats {
    /// Bytes read from the host.
    pub rx_bytes: u64,
    /// Bytes written to the host.
    pub tx_bytes: u64,
    /// Bytes the pty would not take (no reader, buffer full), dropped.
    pub tx_dropped_bytes: u64,
    /// Bytes corrupted on purpose, both directions.
    pub corrupted_bytes: u64,
    /// Times the pty was unplugged.
    pub unplugs: u64,
}

/// What the bench is doing, updated every loop.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// Simulated ms since the bench started.
    pub now_ms: u64,
    /// The controller's own report (modes, fills, latch, counters).
    pub state: State,
    /// The valve outputs now.
    pub outputs: Outputs,
    /// The limits in force.
    pub limits: Limits,
    /// The pty slave now, `None` while unplugged.
    pub pty_path: Option<PathBuf>,
    pub line: LineStats,
}

enum Control {
    Unplug,
    Replug(mpsc::Sender<Result<PathBuf, PtyError>>),
    Corrupt(f64),
    EStopInput(bool),
    Reboot,
}

struct Shared<P> {
    plant: Mutex<P>,
    snapshot: Mutex<Snapshot>,
    stop: AtomicBool,
}

/// A running emulated bench. Dropping it stops the thread and unplugs.
pub struct EmulatedBench<P: Plant> {
    shared: Arc<Shared<P>>,
    control: mpsc::Sender<Control>,
    thread: Option<JoinHandle<()>>,
    link: Option<PathBuf>,
    clock: SimClock,
}

impl<P: Plant> EmulatedBench<P> {
    /// Opens the pty (and its symlink), boots the controller and starts the
    /// bench loop.
    pub fn start(options: BenchOptions, plant: P) -> Result<Self, EmulatorError> {
        let scale = options.time_scale;
        if !(scale.is_finite() && scale > 0.0) {
            return Err(EmulatorError::TimeScale(scale));
        }
        let controller = Controller::new(Config {
            start_ms: 0,
            ..options.controller
        })?;
        let pty = Pty::open(options.link.as_deref())?;
        let clock = SimClock::new(scale);
        let channels = usize::from(options.controller.channels);
        let snapshot = Snapshot {
            now_ms: 0,
            state: controller.state(),
            outputs: outputs_of(&controller, channels),
            limits: *controller.limits(),
            pty_path: Some(pty.slave_path().to_path_buf()),
            line: LineStats::default(),
        };
        let shared = Arc::new(Shared {
            plant: Mutex::new(plant),
            snapshot: Mutex::new(snapshot),
            stop: AtomicBool::new(false),
        });
        let (tx, rx) = mpsc::channel();
        let mut looper = Loop {
            shared: shared.clone(),
            control: rx,
            controller,
            config: options.controller,
            channels,
            pty: Some(pty),
            link: options.link.clone(),
            clock,
            tick_ms: 0,
            host_seen: None,
            line_held: None,
            rx_noise: Corruptor::new(options.corrupt_rate, options.seed),
            tx_noise: Corruptor::new(options.corrupt_rate, options.seed ^ 0x5eed),
            line: LineStats::default(),
        };
        let thread = std::thread::Builder::new()
            .name("paul-bench".into())
            .spawn(move || looper.run())
            .map_err(EmulatorError::Thread)?;
        Ok(EmulatedBench {
            shared,
            control: tx,
            thread: Some(thread),
            link: options.link,
            clock,
        })
    }

    /// The symlink the bench keeps, if one was asked for.
    pub fn link(&self) -> Option<&Path> {
        self.link.as_deref()
    }

    /// The pty slave now (`/dev/pts/N`), `None` while unplugged.
    pub fn pty_path(&self) -> Option<PathBuf> {
        self.snapshot().pty_path
    }

    /// The path a client should open: the symlink if any, else the pty.
    pub fn port_path(&self) -> Option<PathBuf> {
        self.link.clone().or_else(|| self.pty_path())
    }

    /// The bench's clock (simulated ms since start, and its time scale).
    pub fn clock(&self) -> SimClock {
        self.clock
    }

    /// What the bench is doing now.
    pub fn snapshot(&self) -> Snapshot {
        lock(&self.shared.snapshot).clone()
    }

    /// The plant, locked (the bench loop waits while you hold it: be brief).
    pub fn plant(&self) -> MutexGuard<'_, P> {
        lock(&self.shared.plant)
    }

    /// Pulls the cable: the pty closes (the host's reads fail) and the
    /// symlink disappears. The controller keeps running, so its heartbeat
    /// watchdog vents everything if the host stays away.
    pub fn unplug(&self) -> Result<(), EmulatorError> {
        self.control
            .send(Control::Unplug)
            .map_err(|_| EmulatorError::Stopped)
    }

    /// Plugs back in: a new pty, the symlink re-pointed at it. Returns the
    /// new slave path.
    pub fn replug(&self) -> Result<PathBuf, EmulatorError> {
        let (tx, rx) = mpsc::channel();
        self.control
            .send(Control::Replug(tx))
            .map_err(|_| EmulatorError::Stopped)?;
        Ok(rx.recv().map_err(|_| EmulatorError::Stopped)??)
    }

    /// Corrupts this fraction of the bytes in both directions from now on.
    pub fn set_corruption(&self, rate: f64) -> Result<(), EmulatorError> {
        self.control
            .send(Control::Corrupt(rate))
            .map_err(|_| EmulatorError::Stopped)
    }

    /// Sets the hardware e-stop input level.
    pub fn set_estop_input(&self, active: bool) -> Result<(), EmulatorError> {
        self.control
            .send(Control::EStopInput(active))
            .map_err(|_| EmulatorError::Stopped)
    }

    /// Resets the controller as a board reset would (every channel exhausts,
    /// a `HelloReply` is sent unprompted). The pty stays.
    pub fn reboot(&self) -> Result<(), EmulatorError> {
        self.control
            .send(Control::Reboot)
            .map_err(|_| EmulatorError::Stopped)
    }

    /// Waits until `pred` holds for the snapshot, or `timeout` passes.
    pub fn wait_for(
        &self,
        timeout: Duration,
        pred: impl Fn(&Snapshot) -> bool,
    ) -> Option<Snapshot> {
        let deadline = Instant::now() + timeout;
        loop {
            let s = self.snapshot();
            if pred(&s) {
                return Some(s);
            }
            if Instant::now() >= deadline {
                return None;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Stops the bench loop and unplugs.
    pub fn stop(mut self) {
        self.halt();
    }

    fn halt(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl<P: Plant> Drop for EmulatedBench<P> {
    fn drop(&mut self) {
        self.halt();
    }
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

fn outputs_of(c: &Controller, channels: usize) -> Outputs {
    Outputs {
        valves: c.outputs(),
        channels,
        led: c.led(),
    }
}

/// Most simulated ms the bench catches up after its thread was held up; a
/// longer stall slips the clock (see [`SimClock::slip`]). Well under the
/// heartbeat timeout, so a stall of this process never reads as a silent host.
pub const MAX_CATCH_UP_MS: u64 = 50;

/// A live host late on a loaded machine must not read as a dead one. The
/// pty between them is slower than a real line: the kernel moves every
/// byte written to one end to the other end's reader in a worker thread of
/// ordinary priority, and beside a busy CPU that worker was measured
/// holding the host's heartbeats back for up to a second (at 50× a 20 ms
/// stall is already 1000 simulated ms). So while the host still holds the
/// line ([`host_holds_line`]) and has been quiet for less than this much
/// real time, the bench's clock waits for it, never running more than half
/// the heartbeat timeout past the host's last bytes: the whole simulated
/// world holds, physics included, as a co-simulation waits for a late
/// participant. A host that let go of the line (a killed gateway's lock
/// goes with it) or stays quiet longer is gone: the clock runs on and the
/// watchdog vents, at every time scale.
pub const HOST_STALL_WALL: Duration = Duration::from_millis(2000);

/// How often, in real time, the bench looks again whether a late host
/// still holds the line.
pub const LINE_CHECK_PERIOD: Duration = Duration::from_millis(5);

/// Whether a process holds the `flock(2)` lock the gateway takes on the
/// bench's port (`/dev/pts/N`), read from `/proc/locks`: a gateway that is
/// killed loses it at once, with its descriptors.
pub fn host_holds_line(slave: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    let Ok(meta) = std::fs::metadata(slave) else {
        return false;
    };
    let dev = meta.dev();
    let key = format!(
        "{:02x}:{:02x}:{}",
        nix::sys::stat::major(dev),
        nix::sys::stat::minor(dev),
        meta.ino()
    );
    let Ok(locks) = std::fs::read_to_string("/proc/locks") else {
        return false;
    };
    locks.lines().any(|l| {
        let mut f = l.split_whitespace().skip(1);
        f.next() == Some("FLOCK") && f.nth(3) == Some(key.as_str())
    })
}

/// The bench thread's state.
struct Loop<P> {
    shared: Arc<Shared<P>>,
    control: mpsc::Receiver<Control>,
    controller: Controller,
    config: Config,
    channels: usize,
    pty: Option<Pty>,
    link: Option<PathBuf>,
    clock: SimClock,
    /// The last simulated ms the controller was ticked to.
    tick_ms: u64,
    /// When the host's bytes last arrived: real instant and simulated ms.
    host_seen: Option<(Instant, u64)>,
    /// When the bench last looked whether the host holds the line, and
    /// what it found.
    line_held: Option<(Instant, bool)>,
    rx_noise: Corruptor,
    tx_noise: Corruptor,
    line: LineStats,
}

impl<P: Plant> Loop<P> {
    fn run(&mut self) {
        let mut buf = [0u8; 512];
        while !self.shared.stop.load(Ordering::SeqCst) {
            self.handle_control();
            // Bytes first, stamped with the current tick.
            self.receive(&mut buf);
            // The clock is read once: `now` is only ever lowered after it.
            // Read again after a slip, a thread preempted between the two
            // (a loaded machine does that for tens of ms, a whole heartbeat
            // timeout at 50×) would tick straight past the hold and the
            // catch-up limit.
            let mut now = self.clock.now_ms();
            if let Some(hold) = self.wait_for_host_ms() {
                let hold = hold.max(self.tick_ms);
                if now > hold && self.host_holds_line() {
                    self.clock.slip(now - hold);
                    now = hold;
                }
            }
            let catch_up = self.tick_ms + MAX_CATCH_UP_MS;
            if now > catch_up {
                self.clock.slip(now - catch_up);
                now = catch_up;
            }
            if now > self.tick_ms {
                let mut plant = lock(&self.shared.plant);
                while self.tick_ms < now {
                    let during = outputs_of(&self.controller, self.channels);
                    self.tick_ms += 1;
                    self.controller.tick(self.tick_ms as u32);
                    plant.apply(self.tick_ms, &during);
                }
            }
            self.transmit();
            self.publish();
            // A sleep, not a poll of the pty: a poll that finds nothing waits
            // for the kernel worker that moves the pty's bytes, and that
            // worker can be seconds late on a loaded machine, the bench
            // with it. The next tick reads what came.
            let next = self.clock.instant_of(self.tick_ms + 1);
            std::thread::sleep(next.saturating_duration_since(Instant::now()));
        }
        self.pty = None;
    }

    /// The simulated ms the clock may not pass while the bench waits for a
    /// late host that still holds the line ([`HOST_STALL_WALL`]); `None`:
    /// run freely.
    fn wait_for_host_ms(&self) -> Option<u64> {
        let (seen, at_ms) = self.host_seen?;
        if seen.elapsed() >= HOST_STALL_WALL {
            return None;
        }
        let timeout = u64::from(self.controller.limits().heartbeat_timeout_ms);
        Some(at_ms + timeout / 2)
    }

    /// [`host_holds_line`] for this bench's pty, looked up at most every
    /// [`LINE_CHECK_PERIOD`].
    fn host_holds_line(&mut self) -> bool {
        if let Some((at, held)) = self.line_held {
            if at.elapsed() < LINE_CHECK_PERIOD {
                return held;
            }
        }
        let held = self
            .pty
            .as_ref()
            .is_some_and(|p| host_holds_line(p.slave_path()));
        self.line_held = Some((Instant::now(), held));
        held
    }

    fn handle_control(&mut self) {
        while let Ok(c) = self.control.try_recv() {
            match c {
                Control::Unplug => {
                    if self.pty.take().is_some() {
                        self.line.unplugs += 1;
                    }
                }
                Control::Replug(reply) => {
                    self.pty = None;
                    let r = Pty::open(self.link.as_deref()).map(|p| {
                        let path = p.slave_path().to_path_buf();
                        self.pty = Some(p);
                        path
                    });
                    let _ = reply.send(r);
                }
                Control::Corrupt(rate) => {
                    self.rx_noise.set_rate(rate);
                    self.tx_noise.set_rate(rate);
                }
                Control::EStopInput(active) => self.controller.estop_input(active),
                Control::Reboot => {
                    let config = Config {
                        start_ms: self.tick_ms as u32,
                        ..self.config
                    };
                    if let Ok(c) = Controller::new(config) {
                        self.controller = c;
                    }
                }
            }
        }
    }

    fn receive(&mut self, buf: &mut [u8]) {
        let Some(pty) = &mut self.pty else { return };
        loop {
            match pty.read_available(buf) {
                Ok(0) => break,
                Ok(n) => {
                    let bytes = &mut buf[..n];
                    self.line.rx_bytes += n as u64;
                    self.host_seen = Some((Instant::now(), self.tick_ms));
                    self.rx_noise.apply(bytes);
                    self.controller.on_bytes(bytes, self.tick_ms as u32);
                }
                // EIO while no host holds the slave: nothing to read.
                Err(_) => break,
            }
        }
    }

    fn transmit(&mut self) {
        let mut frame = [0u8; MAX_ENCODED_LEN];
        while let Some(n) = self.controller.poll_transmit(&mut frame) {
            let bytes = &mut frame[..n];
            self.tx_noise.apply(bytes);
            let sent = match &mut self.pty {
                Some(p) => p.write_available(bytes).unwrap_or(0),
                None => 0,
            };
            self.line.tx_bytes += sent as u64;
            self.line.tx_dropped_bytes += (n - sent) as u64;
        }
    }

    fn publish(&mut self) {
        self.line.corrupted_bytes = self.rx_noise.corrupted() + self.tx_noise.corrupted();
        let mut s = lock(&self.shared.snapshot);
        s.now_ms = self.tick_ms;
        s.state = self.controller.state();
        s.outputs = outputs_of(&self.controller, self.channels);
        s.limits = *self.controller.limits();
        s.line = self.line;
        match (&self.pty, &s.pty_path) {
            (Some(p), Some(old)) if old == p.slave_path() => {}
            (Some(p), _) => s.pty_path = Some(p.slave_path().to_path_buf()),
            (None, _) => s.pty_path = None,
        }
    }
}

/// Modes of the driven channels, for display.
pub fn modes_text(o: &Outputs) -> String {
    o.modes()
        .iter()
        .map(|m| match m {
            ChannelMode::Hold => 'h',
            ChannelMode::Inflate => 'I',
            ChannelMode::Exhaust => 'e',
        })
        .collect()
}

const _: () = assert!(MAX_CHANNELS >= 9);
