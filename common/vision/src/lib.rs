//! The rig's vision, plain and synchronous (OpenCV, no zenoh): what the
//! camera service detects in each frame, what the triangulator makes of the
//! cameras' detections, and how a calibration is estimated from images
//! (the calibration file itself is `paul_common::calibration`'s).
//!
//! - [`detect`]: the per-frame beacon detector (DESIGN §7);
//! - [`calibrate`]: intrinsics and extrinsics estimated from checkerboard images;
//! - [`undistort`]: pixels to normalised image coordinates;
//! - [`matcher`]: frames of every camera grouped by capture stamp;
//! - [`triangulate`]: one point from N ≥ 2 views (DLT, then Gauss–Newton);
//! - [`kabsch`]: the beacon's known geometry fitted to the three centres;
//! - [`rigid`]: that fit refined on the pixels of every view;
//! - [`lm`]: the Levenberg–Marquardt descent both pose fits share;
//! - [`visible`]: what shows of a disc that nearer discs partly cover;
//! - [`model_fit`]: the beacon's pose fitted to what every camera shows of it;
//! - [`pose`]: one frame set to one `BeaconPose`, with the gates and reasons.

pub mod calibrate;
pub mod detect;
pub mod kabsch;
pub mod lm;
pub mod matcher;
pub mod model_fit;
pub mod pose;
pub mod rigid;
pub mod triangulate;
pub mod undistort;
pub mod visible;

#[cfg(test)]
mod opencv_yaml;
