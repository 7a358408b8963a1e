//! Reading datasets back: every sample on every `paul.DatasetSample` channel
//! of an MCAP file, tolerating a file whose writer was killed (no summary):
//! every complete chunk is recovered and the reading stops cleanly at the
//! truncation.

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use mcap::records::Record;
use mcap::McapError;

use super::scan::Records;
use super::writer::{DatasetInfo, DATASET_METADATA};
use super::{DatasetError, DATASET_SAMPLE_SCHEMA};
use crate::msg::DatasetSample;

/// What was found reading one file.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadReport {
    pub path: PathBuf,
    /// The `paul.dataset` metadata record, if the file has one.
    pub info: Option<DatasetInfo>,
    /// Samples read (recovered, if the file was truncated).
    pub samples: u64,
    /// Messages on other channels (poses, images, ... of a recording).
    pub other_messages: u64,
    /// `None` for a complete file; for a file that ends early (its writer was
    /// killed), what was found at the end. Everything before was recovered.
    pub truncated: Option<String>,
}

impl ReadReport {
    /// Whether the file was written to the end (summary, footer, magic).
    pub fn is_complete(&self) -> bool {
        self.truncated.is_none()
    }
}

/// The samples of one file and what was found reading it.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    pub samples: Vec<DatasetSample>,
    pub report: ReadReport,
}

/// Several sessions read together.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetUnion {
    /// Every distinct sample, in file order; a sample is identified by
    /// `(rig, dataset, index)` and a repeat of one already seen is dropped
    /// (the same session given twice, or a file and its recovered copy).
    pub samples: Vec<DatasetSample>,
    /// One report per file, in the order given.
    pub sessions: Vec<ReadReport>,
    /// Samples dropped as repeats.
    pub duplicates: u64,
}

/// Reads the dataset samples of the MCAP file at `path`.
pub fn read_dataset(path: impl AsRef<Path>) -> Result<Dataset, DatasetError> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        action: "read the file",
        source,
    })?;
    parse_dataset(&bytes, path)
}

/// Reads every file in `paths` and joins their samples.
pub fn read_datasets<P: AsRef<Path>>(
    paths: impl IntoIterator<Item = P>,
) -> Result<DatasetUnion, DatasetError> {
    let mut union = DatasetUnion {
        samples: Vec::new(),
        sessions: Vec::new(),
        duplicates: 0,
    };
    let mut seen = HashSet::new();
    for path in paths {
        let dataset = read_dataset(path)?;
        for sample in dataset.samples {
            if seen.insert((sample.rig.clone(), sample.dataset.clone(), sample.index)) {
                union.samples.push(sample);
            } else {
                union.duplicates += 1;
            }
        }
        union.sessions.push(dataset.report);
    }
    Ok(union)
}

/// Reads the dataset samples of an MCAP file already in memory; `origin`
/// names it in reports and errors.
pub fn parse_dataset(bytes: &[u8], origin: impl Into<PathBuf>) -> Result<Dataset, DatasetError> {
    let path = origin.into();
    let mut report = ReadReport {
        path: path.clone(),
        info: None,
        samples: 0,
        other_messages: 0,
        truncated: None,
    };
    let mut samples = Vec::new();
    if !bytes.starts_with(mcap::MAGIC) {
        if mcap::MAGIC.starts_with(bytes) {
            // Killed before its first flush: a prefix of the magic, or empty.
            report.truncated = Some(format!("only {} bytes, no records", bytes.len()));
            return Ok(Dataset { samples, report });
        }
        return Err(DatasetError::NotMcap { path });
    }
    // Schema id → name; channel id → (topic, is a dataset channel).
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, (String, bool)> = HashMap::new();
    // A file whose writer finished ends with a footer and the magic. One
    // without was cut short: its last record may be partial, or a chunk whose
    // header the writer had not yet filled in. Damage there is the
    // truncation; damage in a finished file is corruption.
    let finished = bytes.ends_with(mcap::MAGIC) && mcap::read::footer(bytes).is_ok();
    let mut footer = false;
    for record in Records::new(bytes) {
        let record = match record {
            Ok(record) => record,
            Err(e) if finished => return Err(corrupt(&path, samples.len(), &e)),
            Err(e) => {
                let what = match e {
                    McapError::UnexpectedEof => "in the middle of a record".to_owned(),
                    other => format!("in an unfinished chunk ({other})"),
                };
                report.truncated = Some(format!(
                    "the file ends {what}, after {} samples",
                    samples.len()
                ));
                break;
            }
        };
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(channel) => {
                let is_dataset = schemas
                    .get(&channel.schema_id)
                    .is_some_and(|name| name == DATASET_SAMPLE_SCHEMA);
                if is_dataset && channel.message_encoding != "json" {
                    return Err(DatasetError::BadEncoding {
                        path,
                        topic: channel.topic,
                        encoding: channel.message_encoding,
                    });
                }
                channels.insert(channel.id, (channel.topic, is_dataset));
            }
            Record::Message { header, data } => match channels.get(&header.channel_id) {
                Some((topic, true)) => {
                    let sample = serde_json::from_slice(&data).map_err(|source| {
                        DatasetError::BadSample {
                            path: path.clone(),
                            topic: topic.clone(),
                            position: samples.len() as u64,
                            sequence: header.sequence,
                            source,
                        }
                    })?;
                    samples.push(sample);
                }
                Some((_, false)) => report.other_messages += 1,
                None => {
                    let detail = format!(
                        "message {} is on channel {}, which was never declared",
                        header.sequence, header.channel_id
                    );
                    return Err(DatasetError::Corrupt {
                        path,
                        recovered: samples.len() as u64,
                        detail,
                    });
                }
            },
            Record::Metadata(meta) if meta.name == DATASET_METADATA => {
                let info = DatasetInfo::from_metadata(&meta.metadata).map_err(|detail| {
                    DatasetError::BadMetadata {
                        path: path.clone(),
                        detail,
                    }
                })?;
                report.info = Some(info);
            }
            Record::Footer(_) => footer = true,
            _ => {}
        }
    }
    if report.truncated.is_none() && !footer {
        report.truncated = Some(format!(
            "the file has no footer, after {} samples",
            samples.len()
        ));
    }
    report.samples = samples.len() as u64;
    Ok(Dataset { samples, report })
}

fn corrupt(path: &Path, recovered: usize, error: &McapError) -> DatasetError {
    DatasetError::Corrupt {
        path: path.to_path_buf(),
        recovered: recovered as u64,
        detail: error.to_string(),
    }
}
