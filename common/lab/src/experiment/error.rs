//! Why an experiment stopped: [`ExperimentError`], whose sentence says what
//! the experiment was doing and why it could not go on, and [`During`], which
//! adds the "what" to a failed call.

use paul_common::alive::AliveError;
use paul_common::dataset::DatasetError;
use paul_common::motion::{MotionError, StepError};
use paul_common::query::QueryError;
use paul_kinematics::SolverError;

use crate::report::ReportError;

/// Why an experiment stopped.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// Options that cannot run; the sentence names the flag and what it takes.
    #[error("{0}")]
    Options(String),
    /// The rig cannot go on with the experiment: a campaign failed, the
    /// recorder went silent, a run measured nothing.
    #[error("{0}")]
    Rig(String),
    /// A step on the rig failed: the motion service's sentence.
    #[error(transparent)]
    Step(#[from] StepError),
    /// Writing the report failed.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A call the experiment made failed while doing `what`.
    #[error("{what}: {cause}")]
    During { what: String, cause: Cause },
}

/// What failed under an [`ExperimentError::During`].
#[derive(Debug, thiserror::Error)]
pub enum Cause {
    /// Joining the rig or a move through the motion service.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// A service the experiment needs is not running.
    #[error(transparent)]
    Missing(#[from] AliveError),
    /// A query to a service (recorder, simulated rig, gateway).
    #[error(transparent)]
    Query(#[from] QueryError),
    /// Reading a dataset.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Building a model from the samples.
    #[error(transparent)]
    Model(#[from] SolverError),
    /// A file or folder.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A step on the rig.
    #[error(transparent)]
    Step(#[from] StepError),
    /// zenoh itself (a subscription).
    #[error("{0}")]
    Zenoh(String),
}

impl From<zenoh::Error> for Cause {
    fn from(e: zenoh::Error) -> Self {
        Cause::Zenoh(paul_common::one_line(&e.to_string()))
    }
}

/// Says what was being done when a call failed.
pub trait During<T> {
    fn during(self, what: impl Into<String>) -> Result<T, ExperimentError>;
    fn during_with(self, what: impl FnOnce() -> String) -> Result<T, ExperimentError>;
}

impl<T, E: Into<Cause>> During<T> for Result<T, E> {
    fn during(self, what: impl Into<String>) -> Result<T, ExperimentError> {
        self.map_err(|e| ExperimentError::During {
            what: what.into(),
            cause: e.into(),
        })
    }

    fn during_with(self, what: impl FnOnce() -> String) -> Result<T, ExperimentError> {
        self.map_err(|e| ExperimentError::During {
            what: what(),
            cause: e.into(),
        })
    }
}

/// `Err(ExperimentError::Options(..))` unless `ok`.
pub fn ensure_options(ok: bool, why: impl FnOnce() -> String) -> Result<(), ExperimentError> {
    if ok {
        Ok(())
    } else {
        Err(ExperimentError::Options(why()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failure_says_what_was_being_done_once() {
        let io = std::io::Error::new(std::io::ErrorKind::PermissionDenied, "permission denied");
        let e = Err::<(), _>(io).during("creating reports/x").unwrap_err();
        assert_eq!(e.to_string(), "creating reports/x: permission denied");
        // Printed as a chain (anyhow's `{:#}`), the cause is not said twice.
        assert_eq!(
            format!("{:#}", anyhow::Error::new(e)),
            "creating reports/x: permission denied"
        );
    }
}
