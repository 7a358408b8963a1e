//! Camera capture: grabs frames (v4l2, file or simulated), detects the
//! beacon's LED spheres and publishes `<ns>/camera/<cam>/blobs` for every
//! frame and JPEG frames on `<ns>/camera/<cam>/image` at a lower rate.
//! One process per camera (`paul-camera --camera cam0`).
//!
//! The per-frame beacon detector (DESIGN §7) is `paul_vision::detect`.
//!
//! - [`source`]: V4L2, video file, image folder and simulated sources, and
//!   the capture loop that reopens a failed one with back-off;
//! - [`service`]: the process: capture and detector threads, publishers,
//!   drops, `<ns>/camera/<cam>/info`;
//! - [`rig`]: what a camera takes from the rig file.

pub mod rig;
pub mod service;
pub mod source;

pub use service::{run, CameraError};

use paul_common::config::CameraSource;
use paul_common::LoadedConfig;
use serde::Serialize;

/// What `<ns>/camera/info` reports of the config: the rig's cameras.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub cameras: Vec<CameraSummary>,
}

/// One `[[cameras]]` entry in [`Summary`].
#[derive(Debug, Clone, Serialize)]
pub struct CameraSummary {
    pub name: String,
    pub source: CameraSource,
    pub width: u32,
    pub height: u32,
    pub fps: f64,
    pub image_fps: f64,
}

/// The config summary of `<ns>/camera/info`.
pub fn summary(cfg: &LoadedConfig) -> Summary {
    Summary {
        cameras: cfg
            .rig
            .cameras
            .iter()
            .map(|c| CameraSummary {
                name: c.name.clone(),
                source: c.source,
                width: c.width,
                height: c.height,
                fps: c.fps,
                image_fps: c.image_fps,
            })
            .collect(),
    }
}
