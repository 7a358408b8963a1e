//! The recorder's one error type.

use paul_common::dataset::DatasetError;

/// What stopped the recorder service or one of its jobs.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    /// Reading or writing an MCAP file failed (the variant names the file).
    #[error(transparent)]
    File(#[from] DatasetError),
    /// A zenoh declaration failed.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A request the recorder cannot carry out, in words.
    #[error("{0}")]
    Refused(String),
}

impl From<zenoh::Error> for RecorderError {
    fn from(e: zenoh::Error) -> Self {
        Self::Zenoh(e.to_string())
    }
}
