//! Shared contracts of the PAUL rig software.
//!
//! Every process of the rig depends on this crate for what they say to each
//! other and how they join the rig:
//! - [`msg`]: the public JSON shapes (DESIGN §11), once;
//! - [`access`]: who may do what on the rig's zenoh network, and the router config;
//! - [`keys`]: the zenoh key expressions under the rig's namespace (DESIGN §3);
//! - [`config`]: the rig file (DESIGN §4) with validation;
//! - [`calibration`]: the cameras' calibration file (OpenCV YAML), one reader and writer;
//! - [`utc`]: wall-clock instants as UTC calendar text;
//! - [`geometry`]: beacon orientation, quaternion and Euler conventions;
//! - [`backbone`]: the arm's constant-curvature centre line;
//! - [`path_file`]: path files of move targets (CSV or JSON), read whole;
//! - [`shape`]: squares, triangles and circles for paths: their targets and
//!   how far a point is from their outline;
//! - [`session`]: zenoh session set-up from the config and the command line;
//! - [`credentials`]: the user and password a process signs in to the router with;
//! - [`query`]: typed zenoh queries and replies, with the shared error body;
//! - [`runner`]: logging, signals, liveliness, systemd notification, `info`;
//! - [`alive`]: who is alive on the rig, watched from liveliness, and the
//!   rig's status;
//! - [`motion`]: a client's handle on the motion service and the solver
//!   (moves, paths, the drive step, predictions) and how a move is steered;
//! - [`dataset`]: datasets and recordings in MCAP, with Foxglove schemas;
//! - [`scene`]: the live scene in Foxglove's own schemas (feature `scene`),
//!   for the viewer and the recorder.
//!
//! Cargo features split the contract from the runtime: with
//! `default-features = false` a tool gets the types, keys, config and
//! geometry alone, without zenoh, tokio or mcap. `runtime` (default) adds
//! [`session`], [`query`], [`runner`], [`alive`] and [`motion`]; `mcap` (default) adds [`dataset`].

pub mod access;
#[cfg(feature = "runtime")]
pub mod alive;
pub mod backbone;
pub mod calibration;
pub mod config;
#[cfg(feature = "runtime")]
pub mod credentials;
#[cfg(feature = "mcap")]
pub mod dataset;
pub mod geometry;
pub mod keys;
#[cfg(feature = "runtime")]
pub mod motion;
pub mod msg;
pub mod path_file;
#[cfg(feature = "runtime")]
pub mod query;
#[cfg(feature = "runtime")]
pub mod runner;
#[cfg(feature = "scene")]
pub mod scene;
#[cfg(feature = "runtime")]
pub mod session;
pub mod shape;
pub mod utc;

pub use config::{LoadedConfig, RigConfig};
pub use keys::Keys;

/// Nanoseconds since the Unix epoch on the wall clock, now.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// A multi-line message (zenoh's, toml's) folded onto one line.
pub fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
