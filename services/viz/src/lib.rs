//! `paul-viz`: the rig's live view in Foxglove. A Foxglove WebSocket server
//! (the `foxglove` SDK's, bound to the rig file's `[viz] host`/`port`,
//! 127.0.0.1:8765 by default) that subscribes over zenoh and streams, in
//! Foxglove's own schemas:
//! - the scene of [`paul_common::scene`] (spheres, arm, cube; the beacon
//!   pose; the cameras' transforms and calibrations; the blobs as image
//!   annotations), the same code the recorder writes into its MCAP files;
//! - the camera images (`foxglove.CompressedImage`);
//! - the valve state, the campaign progress, the raw beacon pose and who is
//!   alive, as JSON for the Plot and Raw Messages panels;
//! - a status message naming the services that are down and the streams
//!   gone quiet.
//!
//! The plain parts ([`health`], [`throttle`]) are unit-tested without zenoh;
//! [`service::run`] wires them to zenoh and the server.

pub mod health;
pub mod service;
pub mod throttle;

#[cfg(test)]
mod arm_check;

pub use service::{run, summary, Settings, VizError};
