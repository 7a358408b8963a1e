//! The digital twin of the PAUL rig (DESIGN §5), plain and deterministic
//! (no zenoh, no bench): what the simulated rig (`paul-sim`) runs, what the
//! simulated cameras render and what `paulctl dataset generate` draws from.
//!
//! - [`physics`]: bladders (flow split, slow exhaust, burst and leaks),
//!   chambers (saturating elongation behind a play operator), piecewise
//!   constant curvature, gravity and payload, second-order settling;
//! - [`render`]: virtual cameras (pinhole with OpenCV's distortion), BGR
//!   frames of the arm body, the glowing beacon spheres, clutter and noise,
//!   and a calibration checkerboard;
//! - [`generator`]: datasets straight from the physics (no cameras, no
//!   serial), marked as generated.

pub mod generator;
pub mod physics;
pub mod render;
