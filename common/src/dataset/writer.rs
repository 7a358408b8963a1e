//! [`DatasetWriter`]: one dataset session to one MCAP file, and
//! [`DatasetInfo`], the metadata record written at its start.

use std::collections::BTreeMap;
use std::path::Path;

use super::recording::{Channel, RecordingSummary, RecordingWriter, WriterOptions};
use super::time::rfc3339_utc;
use super::DatasetError;
use crate::msg::{DatasetSample, SampleSource};

/// Name of the metadata record describing a dataset.
pub const DATASET_METADATA: &str = "paul.dataset";

/// What a dataset is, written as the `paul.dataset` metadata record.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetInfo {
    pub rig: String,
    pub dataset: String,
    /// Camera-measured or generated: a generated dataset must never pass
    /// for a measured one.
    pub source: SampleSource,
    pub t_max_ms: f64,
    /// When the session started, RFC 3339 UTC.
    pub created: String,
}

impl DatasetInfo {
    /// A dataset created now.
    pub fn new(rig: &str, dataset: &str, source: SampleSource, t_max_ms: f64) -> Self {
        Self {
            rig: rig.to_owned(),
            dataset: dataset.to_owned(),
            source,
            t_max_ms,
            created: rfc3339_utc(crate::now_ns()),
        }
    }

    /// The `paul.dataset` metadata record's key/value pairs.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let source = match self.source {
            SampleSource::Camera => "camera",
            SampleSource::Generated => "generated",
            SampleSource::Truth => "truth",
        };
        [
            ("rig", self.rig.clone()),
            ("dataset", self.dataset.clone()),
            ("source", source.to_owned()),
            ("t_max_ms", self.t_max_ms.to_string()),
            ("created", self.created.clone()),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_owned(), v))
        .collect()
    }

    /// Parses the `paul.dataset` record; the error says which key is wrong.
    pub fn from_metadata(map: &BTreeMap<String, String>) -> Result<Self, String> {
        let get = |key: &str| {
            map.get(key)
                .cloned()
                .ok_or_else(|| format!("key `{key}` is missing"))
        };
        let source = match get("source")?.as_str() {
            "camera" => SampleSource::Camera,
            "generated" => SampleSource::Generated,
            "truth" => SampleSource::Truth,
            other => {
                return Err(format!(
                    "key `source` is `{other}`, expected `camera`, `generated` or `truth`"
                ))
            }
        };
        let t_max = get("t_max_ms")?;
        let t_max_ms = t_max
            .parse()
            .map_err(|_| format!("key `t_max_ms` is `{t_max}`, not a number"))?;
        Ok(Self {
            rig: get("rig")?,
            dataset: get("dataset")?,
            source,
            t_max_ms,
            created: get("created")?,
        })
    }
}

/// Writes one dataset session: a `paul.dataset` metadata record, then the
/// samples on a `paul.DatasetSample` channel, each flushed as it is written
/// (by default). Call [`finish`](Self::finish) and check it.
pub struct DatasetWriter {
    recording: RecordingWriter,
    channel: Channel<DatasetSample>,
    info: DatasetInfo,
}

impl DatasetWriter {
    /// Creates the file at `path` with the dataset channel on `topic` (the
    /// zenoh key samples are published on, `<ns>/dataset/sample`), flushing
    /// after every sample.
    pub fn create(
        path: impl AsRef<Path>,
        topic: &str,
        info: DatasetInfo,
    ) -> Result<Self, DatasetError> {
        Self::create_with(path, topic, info, WriterOptions::default())
    }

    /// Like [`create`](Self::create) with explicit writer options.
    pub fn create_with(
        path: impl AsRef<Path>,
        topic: &str,
        info: DatasetInfo,
        options: WriterOptions,
    ) -> Result<Self, DatasetError> {
        let mut recording = RecordingWriter::create(path, options)?;
        recording.write_metadata(DATASET_METADATA, info.to_metadata())?;
        let channel = recording.add_channel::<DatasetSample>(topic)?;
        recording.flush()?;
        Ok(Self {
            recording,
            channel,
            info,
        })
    }

    /// The dataset's metadata.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// Samples written so far.
    pub fn samples_written(&self) -> u64 {
        self.recording.messages_written()
    }

    /// Writes one sample, log time and publish time its `stamp_ns`. Refuses
    /// a sample of another rig, dataset, source or `t_max_ms` than the
    /// dataset's.
    pub fn write(&mut self, sample: &DatasetSample) -> Result<(), DatasetError> {
        let info = &self.info;
        let mismatch = if sample.rig != info.rig {
            Some(("rig", sample.rig.clone(), info.rig.clone()))
        } else if sample.dataset != info.dataset {
            Some(("dataset", sample.dataset.clone(), info.dataset.clone()))
        } else if sample.source != info.source {
            Some(("source", sample.source.to_string(), info.source.to_string()))
        } else if sample.t_max_ms != info.t_max_ms {
            Some((
                "t_max_ms",
                sample.t_max_ms.to_string(),
                info.t_max_ms.to_string(),
            ))
        } else {
            None
        };
        if let Some((field, got, expected)) = mismatch {
            return Err(DatasetError::Mismatch {
                path: self.recording.path().to_path_buf(),
                index: sample.index,
                field,
                got,
                expected,
            });
        }
        self.recording.write(self.channel, sample)
    }

    /// Ends the current chunk now (only needed with `flush_every` > 1).
    pub fn flush(&mut self) -> Result<(), DatasetError> {
        self.recording.flush()
    }

    /// Writes the summary, flushes and syncs the file.
    pub fn finish(self) -> Result<RecordingSummary, DatasetError> {
        self.recording.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn metadata_round_trips_and_names_a_bad_key() {
        let info = DatasetInfo::new("sim-paul", "sim-1200", SampleSource::Generated, 1000.0);
        let map = info.to_metadata();
        assert_eq!(map["source"], "generated");
        assert_eq!(map["t_max_ms"], "1000");
        assert_eq!(DatasetInfo::from_metadata(&map).unwrap(), info);

        let mut bad = map.clone();
        bad.insert("source".into(), "guessed".into());
        let err = DatasetInfo::from_metadata(&bad).unwrap_err();
        assert!(err.contains("`source` is `guessed`"), "{err}");
        bad.remove("rig");
        bad.insert("source".into(), "camera".into());
        assert_eq!(
            DatasetInfo::from_metadata(&bad).unwrap_err(),
            "key `rig` is missing"
        );
    }
}
