//! Beacon triangulator: pairs the cameras' detections by time, triangulates
//! the three spheres and publishes `<ns>/beacon/pose` ([`service`]). The
//! geometry (calibration file, matcher, triangulation, rigid fit, pose gates)
//! is `paul-vision`'s, plain synchronous code unit-tested without zenoh.

pub mod service;

pub use service::{run, summary, Settings, TriangulatorError};
