//! An emulated valve bench (DESIGN §5, §6): the same controller logic as the
//! Arduino Due firmware ([`paul_logic::Controller`]) behind a pseudo-terminal,
//! on a 1 kHz simulated clock, driving a [`Plant`].
//!
//! A serial client (the gateway, `paul-valves --port <link>`) cannot tell it
//! from a board: same frames, same timing, same faults. For tests it can be
//! unplugged and replugged, and made to corrupt bytes on the line.
//!
//! ```no_run
//! use paul_emulator::{BenchOptions, EmulatedBench, RecordingPlant};
//!
//! let bench = EmulatedBench::start(
//!     BenchOptions { link: Some("/tmp/paul-sim/bench".into()), ..BenchOptions::default() },
//!     RecordingPlant::paul(),
//! ).unwrap();
//! println!("bench on {:?}", bench.pty_path());
//! // ... the gateway opens /tmp/paul-sim/bench ...
//! let fills = bench.plant().fills_ms.clone();
//! # let _ = fills;
//! ```
//!
//! - [`bench`]: the bench loop and its handle;
//! - [`plant`]: the [`Plant`] trait and the [`RecordingPlant`];
//! - [`pty`]: the pseudo-terminal and its stable symlink;
//! - [`clock`]: the scaled millisecond clock;
//! - [`corrupt`]: seeded line noise.

pub mod bench;
pub mod clock;
pub mod corrupt;
pub mod plant;
pub mod pty;

pub use bench::{BenchOptions, EmulatedBench, EmulatorError, LineStats, Snapshot, HOST_STALL_WALL};
pub use clock::SimClock;
pub use paul_logic::Config as ControllerConfig;
pub use plant::{Opening, Outputs, Plant, RecordingPlant};
pub use pty::{Pty, PtyError};
