//! Camera capture: grabs frames (v4l2, file or simulated), detects the beacon's LED spheres and publishes `<ns>/camera/<cam>/blobs` and throttled images.
//!
//! Status: this crate only joins the rig so far. Through the shared runner it
//! reads its config sections, joins zenoh, declares its liveliness token and
//! answers `<ns>/camera/info`; its own job comes with its issue.

use paul_common::runner::{BoxError, Context};
use paul_common::LoadedConfig;

/// What `<ns>/camera/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> serde_json::Value {
    serde_json::json!({ "cameras": cfg.rig.cameras.iter().map(|c| serde_json::json!({"name": c.name, "source": c.source, "width": c.width, "height": c.height, "fps": c.fps})).collect::<Vec<_>>() })
}

/// Runs the service until `ctx.shutdown` resolves.
pub async fn run(ctx: Context) -> Result<(), BoxError> {
    ctx.shutdown.wait().await;
    Ok(())
}
