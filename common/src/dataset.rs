//! MCAP datasets and recordings (DESIGN §8).
//!
//! A dataset session is one MCAP file: a `paul.dataset` metadata record (rig,
//! dataset, source, `t_max_ms`, created), then the samples as JSON on a channel
//! whose topic is the zenoh key they are published on (`<ns>/dataset/sample`),
//! schema `paul.DatasetSample` (encoding `jsonschema`). Every sample ends its
//! chunk by default, so a killed writer loses at most the sample in flight and
//! [`read_dataset`] recovers the rest from a file without a summary.
//!
//! [`RecordingWriter`] is the general form for the recorder: channels of any
//! [`JsonMessage`], e.g. beacon poses as [`foxglove::PoseInFrame`], camera
//! frames as [`foxglove::CompressedImage`] and valve states as
//! `paul.ValveState`, which Foxglove opens as they are.
//!
//! ```
//! use paul_common::dataset::{read_dataset, DatasetInfo, DatasetWriter};
//! use paul_common::msg::SampleSource;
//! # fn sample() -> paul_common::msg::DatasetSample {
//! #     serde_json::from_str(r#"{"rig":"sim-paul","dataset":"sim-1200","index":0,
//! #       "stamp_ns":1,"t_max_ms":1000.0,"times_pct":[0,0,0,0,0,0,0,0,0],
//! #       "position_mm":[0,0,-390],"quaternion_wxyz":[1,0,0,0],"euler_zyx_deg":[0,0,0],
//! #       "spheres_mm":{"green":[0,0,-390],"red":[10,0,-390],"blue":[0,10,-390]},
//! #       "reprojection_px":0,"settle_ms":800,"source":"generated",
//! #       "meta":{"pressure_bar":1.2,"temperature_c":20,"payload_g":0}}"#).unwrap()
//! # }
//! # fn main() -> Result<(), paul_common::dataset::DatasetError> {
//! let path = std::env::temp_dir().join(format!("paul-doc-{}.mcap", std::process::id()));
//! let info = DatasetInfo::new("sim-paul", "sim-1200", SampleSource::Generated, 1000.0);
//! let mut writer = DatasetWriter::create(&path, "paul/dataset/sample", info)?;
//! writer.write(&sample())?;
//! writer.finish()?; // writes the summary: call it and check it
//!
//! let dataset = read_dataset(&path)?;
//! assert_eq!(dataset.samples, vec![sample()]);
//! assert!(dataset.report.is_complete());
//! # std::fs::remove_file(&path).ok();
//! # Ok(())
//! # }
//! ```

mod error;
pub mod foxglove;
mod raw;
mod reader;
mod recording;
mod scan;
mod schema;
mod time;
mod writer;

pub use error::DatasetError;
pub use raw::{read_raw, RawMessage, RawRecording};
pub use reader::{parse_dataset, read_dataset, read_datasets, Dataset, DatasetUnion, ReadReport};
pub use recording::{Channel, RawChannel, RecordingSummary, RecordingWriter, WriterOptions};
pub use schema::{JsonMessage, DATASET_SAMPLE_SCHEMA, VALVE_STATE_SCHEMA};
pub use writer::{DatasetInfo, DatasetWriter, DATASET_METADATA};

/// Chunk compression formats, for [`WriterOptions::compression`].
pub use mcap::Compression;
