//! The one error type of dataset and recording files: every variant names the
//! file and says what is wrong with it.

use std::path::PathBuf;

/// What went wrong reading or writing an MCAP dataset or recording.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The operating system refused to create, read, write or sync the file.
    #[error("{}: cannot {action}: {source}", path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// The file does not start with the MCAP magic bytes.
    #[error("{}: not an MCAP file (it does not start with the MCAP magic bytes)", path.display())]
    NotMcap { path: PathBuf },
    /// The MCAP library refused an operation while writing.
    #[error("{}: MCAP writer failed to {action}: {source}", path.display())]
    Write {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: mcap::McapError,
    },
    /// The file is damaged in a way that is not a clean truncation (bad chunk
    /// CRC, undecodable record, a message on a channel never declared, ...).
    #[error("{}: damaged MCAP file after {recovered} dataset samples: {detail}", path.display())]
    Corrupt {
        path: PathBuf,
        recovered: u64,
        detail: String,
    },
    /// A message on a `paul.DatasetSample` channel does not parse as a sample.
    #[error(
        "{}: message {position} (sequence {sequence}) on dataset channel `{topic}` is not a valid DatasetSample: {source}",
        path.display()
    )]
    BadSample {
        path: PathBuf,
        topic: String,
        /// 0-based position of the message on the dataset channel.
        position: u64,
        /// The MCAP sequence number of the message.
        sequence: u32,
        #[source]
        source: serde_json::Error,
    },
    /// A dataset channel whose message encoding is not `json`.
    #[error(
        "{}: dataset channel `{topic}` has message encoding `{encoding}`, expected `json`",
        path.display()
    )]
    BadEncoding {
        path: PathBuf,
        topic: String,
        encoding: String,
    },
    /// The `paul.dataset` metadata record is missing a key or has a bad value.
    #[error("{}: metadata record `paul.dataset`: {detail}", path.display())]
    BadMetadata { path: PathBuf, detail: String },
    /// A sample handed to a dataset writer disagrees with the dataset's metadata.
    #[error(
        "{}: sample {index} has {field} {got} but the dataset was created with {expected}",
        path.display()
    )]
    Mismatch {
        path: PathBuf,
        index: u64,
        field: &'static str,
        got: String,
        expected: String,
    },
    /// A message could not be written as JSON (e.g. a NaN, which JSON cannot carry).
    #[error("{}: cannot encode a message for `{topic}`: {detail}", path.display())]
    Encode {
        path: PathBuf,
        topic: String,
        detail: String,
    },
}
