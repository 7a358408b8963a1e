//! Beacon triangulator: pairs the cameras' detections by time, triangulates
//! the three spheres and publishes `<ns>/beacon/pose` ([`service`]); it also
//! estimates the calibration `paulctl calibrate` asks for over zenoh
//! ([`calibration`]), since it links OpenCV already. The
//! geometry (calibration file, matcher, triangulation, rigid fit, pose gates)
//! is `paul-vision`'s, plain synchronous code unit-tested without zenoh.

pub mod calibration;
pub mod service;

pub use service::{run, summary, Settings, TriangulatorError};
