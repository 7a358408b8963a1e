//! Beacon triangulator: pairs the cameras' detections by time, triangulates the three spheres and publishes `<ns>/beacon/pose`.
//!
//! Status: this crate only joins the rig so far. Through the shared runner it
//! reads its config sections, joins zenoh, declares its liveliness token and
//! answers `<ns>/triangulator/info`; its own job comes with its issue.

use paul_common::runner::{BoxError, Context};
use paul_common::LoadedConfig;

/// What `<ns>/triangulator/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> serde_json::Value {
    serde_json::json!({ "cameras": cfg.rig.cameras.iter().map(|c| c.name.clone()).collect::<Vec<_>>(), "calibration": cfg.rig.calibration.file.as_ref().map(|p| cfg.resolve(p)) })
}

/// Runs the service until `ctx.shutdown` resolves.
pub async fn run(ctx: Context) -> Result<(), BoxError> {
    ctx.shutdown.wait().await;
    Ok(())
}
