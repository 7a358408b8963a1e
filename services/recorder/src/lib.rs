//! Dataset recorder: runs sampling campaigns and records dataset samples,
//! poses, images and valve states to MCAP.
//!
//! - [`channels`]: how a message of a zenoh key is stored (schemas, Foxglove views);
//! - [`session`]: a recording's files, split by size or duration, flushed every second;
//! - [`record`]: recording key expressions (`<ns>/recorder/control`);
//! - [`seal`]: a file left readable by every MCAP reader when a write fails (a full disk);
//! - [`campaign`]: campaigns (`<ns>/recorder/campaign`, `<ns>/recorder/progress`);
//! - [`service`]: the zenoh side, [`run`].
//!
//! The core (the writer, splitting, flushing) is plain,
//! synchronous and unit-tested without zenoh.

pub mod campaign;
pub mod channels;
mod error;
pub mod record;
pub mod seal;
pub mod service;
pub mod session;

pub use error::RecorderError;
pub use service::run;

use paul_common::msg::RecorderInfo;
use paul_common::LoadedConfig;

/// What `<ns>/recorder/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> RecorderInfo {
    RecorderInfo {
        dir: cfg.resolve(&cfg.rig.recorder.dir),
        t_max_ms: cfg.rig.rig.t_max_ms,
        time_scale: cfg.rig.rig.time_scale,
    }
}
