//! Kinematics solver: loads MCAP datasets and answers `<ns>/solver/fk`, `<ns>/solver/ik` and `<ns>/solver/info`.
//!
//! Status: this crate only joins the rig so far. Through the shared runner it
//! reads its config sections, joins zenoh, declares its liveliness token and
//! answers `<ns>/solver/info`; its own job comes with its issue.

use paul_common::runner::{BoxError, Context};
use paul_common::LoadedConfig;

/// What `<ns>/solver/info` reports of the config.
pub fn summary(cfg: &LoadedConfig) -> serde_json::Value {
    serde_json::json!({ "datasets": cfg.rig.solver.datasets.iter().map(|p| cfg.resolve(p)).collect::<Vec<_>>(), "t_max_ms": cfg.rig.rig.t_max_ms })
}

/// Runs the service until `ctx.shutdown` resolves.
pub async fn run(ctx: Context) -> Result<(), BoxError> {
    ctx.shutdown.wait().await;
    Ok(())
}
