//! Beacon triangulator: pairs the cameras' detections by time, triangulates the three spheres and publishes `<ns>/beacon/pose`.
//!
//! - [`calib`]: the rig's calibration file (OpenCV YAML), read and written;
//! - [`matcher`]: frames of every camera grouped by capture stamp;
//! - [`triangulate`]: one point from N ≥ 2 views (DLT, then Gauss–Newton);
//! - [`kabsch`]: the beacon's known geometry fitted to the three centres;
//! - [`rigid`]: that fit refined on the pixels of every view;
//! - [`pose`]: one frame set to one `BeaconPose`, with the gates and reasons;
//! - [`service`]: the zenoh process around them.
//!
//! Everything but [`service`] is plain synchronous code, unit-tested
//! without zenoh.

pub mod calib;
pub mod calibrate;
pub mod kabsch;
pub mod matcher;
pub mod pose;
pub mod rigid;
pub mod service;
pub mod triangulate;
pub mod undistort;

pub use service::{run, summary, Settings, TriangulatorError};
