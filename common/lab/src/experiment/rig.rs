//! What every experiment that drives the arm shares: joining the rig (and
//! saying what is missing) and where the poses came from.

use paul_common::motion::Motion;
use paul_common::msg::PoseSource;

use super::{Context, During, ExperimentError};

/// Joins the rig for an experiment that moves the arm: [`Motion::open`]
/// checks the motion service, the valve gateway, the solver and, for the
/// beacon's poses, the cameras and the triangulator; the simulated truth
/// needs the simulated rig.
pub async fn open_rig(ctx: &Context<'_>, experiment: &str) -> Result<Motion, ExperimentError> {
    let how = format!(
        "experiment {experiment} drives the arm of the rig in {}",
        ctx.cfg.path.display()
    );
    let mover = Motion::open(ctx.service, ctx.cfg, ctx.steer)
        .await
        .during(how.clone())?;
    if matches!(ctx.steer.pose_source, PoseSource::Truth) {
        paul_common::alive::require_alive(mover.session(), mover.keys(), "sim")
            .await
            .during_with(|| {
                format!(
                    "{how}: the poses come from the simulated truth (--pose-source truth), \
                     which only the simulated rig (paul-sim) publishes"
                )
            })?;
    }
    Ok(mover)
}

/// Where the experiment's measured poses came from, for a report.
pub fn pose_source_text(ctx: &Context<'_>) -> &'static str {
    match ctx.steer.pose_source {
        PoseSource::Beacon => "the cameras' beacon (--pose-source beacon)",
        PoseSource::Truth => "the simulated truth (--pose-source truth)",
    }
}
