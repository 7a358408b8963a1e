//! What every experiment that drives the arm shares: joining the rig (and
//! saying what is missing), the paper's rules for random times, one point
//! measured from zero, whether a failure ends the run, and where the poses
//! came from.

use anyhow::Context as _;
use paul_common::msg::Pose;
use paul_common::RigConfig;
use paul_rig::times::TimeRules;

use super::Context;
use crate::motion::Motion;
use paul_common::msg::PoseSource;

/// Joins the rig for an experiment that moves the arm: [`Motion::open`]
/// checks the motion service, the valve gateway, the solver and, for the
/// beacon's poses, the cameras and the triangulator; the simulated truth
/// needs the simulated rig.
pub async fn open_rig(ctx: &Context<'_>, experiment: &str) -> anyhow::Result<Motion> {
    let how = format!(
        "experiment {experiment} drives the arm of the rig in {}",
        ctx.cfg.path.display()
    );
    let mover = Motion::open(ctx.service, ctx.cfg, ctx.steer)
        .await
        .context(how.clone())?;
    if matches!(ctx.steer.pose_source, PoseSource::Truth) {
        crate::alive::require_alive(mover.session(), mover.keys(), "sim")
            .await
            .with_context(|| {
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

/// The paper's rules for random time vectors on this rig: every segment,
/// below `t_max_ms`, at most `max_inflated_per_segment` bladders of a segment.
pub fn paper_rules(rig: &RigConfig) -> TimeRules {
    TimeRules {
        segments: rig.arm.segments,
        bladders_per_segment: rig.arm.bladders_per_segment,
        per_segment: rig.safety.max_inflated_per_segment,
        t_max_ms: rig.rig.t_max_ms,
    }
}

pub use crate::motion::StepError;

/// One point from zero, as the dataset's samples were measured: vent, set
/// `times`, the settled pose (an error when the bench did not hold them).
pub async fn drive_from_zero(mover: &mut Motion, times: &[f64]) -> Result<(Pose, u64), StepError> {
    mover.drive_from_zero(times).await
}
