//! Shared contracts of the PAUL rig software.
//!
//! Every process of the rig depends on this crate for what they say to each
//! other and how they join the rig:
//! - [`msg`]: the public JSON shapes (DESIGN §11), once;
//! - [`keys`]: the zenoh key expressions under the rig's namespace (DESIGN §3);
//! - [`config`]: the rig file (DESIGN §4) with validation;
//! - [`geometry`]: beacon orientation, quaternion and Euler conventions;
//! - [`session`]: zenoh session set-up from the config and the command line;
//! - [`runner`]: logging, signals, liveliness, systemd notification, `info`.

pub mod config;
pub mod dataset;
pub mod geometry;
pub mod keys;
pub mod msg;
pub mod runner;
pub mod session;

pub use config::{LoadedConfig, RigConfig};
pub use keys::Keys;

/// Nanoseconds since the Unix epoch on the wall clock, now.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
