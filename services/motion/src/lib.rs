//! The motion service: closed-loop moves and paths over zenoh, for any tool
//! (`paulctl`, a lab's Python script, a notebook, another service), one
//! driver of the valves at a time.
//!
//! - [`correct`]: the closed-loop rule, plain and unit-tested;
//! - [`mover`]: the rig as a move sees it, and one move from start to end;
//! - [`path`]: a list of targets (or a shape), checked whole before anything moves;
//! - [`jobs`]: one job at a time, its stop, the last ones' figures;
//! - [`service`]: the zenoh side, [`run`].

pub mod correct;
pub mod jobs;
pub mod mover;
pub mod path;
pub mod service;

pub use service::{run, MotionError};

use paul_common::LoadedConfig;

/// What `<ns>/motion/info` reports of the config.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub t_max_ms: f64,
    pub time_scale: f64,
    pub channels: usize,
}

/// The config summary.
pub fn summary(cfg: &LoadedConfig) -> Summary {
    Summary {
        t_max_ms: cfg.rig.rig.t_max_ms,
        time_scale: cfg.rig.rig.time_scale,
        channels: cfg.rig.arm.channels(),
    }
}
