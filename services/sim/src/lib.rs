//! The simulated PAUL rig (DESIGN §5): everything a laptop needs to behave
//! like the real arm, bench and cameras.
//!
//! - [`physics`]: bladders (flow split, slow exhaust, burst and leaks),
//!   chambers (saturating elongation behind a play operator), piecewise
//!   constant curvature, gravity and payload, second-order settling;
//! - [`render`]: virtual cameras (pinhole with OpenCV's distortion), BGR
//!   frames of the arm body, the glowing beacon spheres, clutter and noise,
//!   and a calibration checkerboard;
//! - [`generator`]: datasets straight from the physics (no cameras, no
//!   serial), marked as generated;
//! - [`service`]: the `paul-sim` process: the emulated bench behind a
//!   pseudo-terminal driving the physics, `<ns>/sim/truth`, fault injection.
//!
//! `render` and `service` (with the emulator and zenoh) come with the default
//! feature `rig`; a tool that only generates datasets (`paulctl`) depends on
//! this crate with `default-features = false` and gets the physics and the
//! generator alone.

pub mod generator;
pub mod physics;
#[cfg(feature = "rig")]
pub mod render;
#[cfg(feature = "rig")]
pub mod service;
