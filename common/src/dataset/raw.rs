//! Every message of an MCAP file as raw bytes with its channel's topic and
//! encodings, in file order, for replaying a recording: tolerant of a file
//! whose writer was killed (everything up to the truncation is returned).

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use mcap::records::Record;

use super::scan::Records;
use super::DatasetError;

/// One recorded message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// The channel's topic (for our recordings, the zenoh key).
    pub topic: String,
    /// The channel's schema name (`""` for a schemaless channel).
    pub schema: String,
    /// The channel's message encoding, e.g. `json`.
    pub encoding: String,
    /// When the recorder received it, ns since the Unix epoch.
    pub log_time_ns: u64,
    /// The instant it describes, ns since the Unix epoch.
    pub publish_time_ns: u64,
    pub sequence: u32,
    pub data: Vec<u8>,
}

/// The messages of one file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawRecording {
    pub path: PathBuf,
    pub messages: Vec<RawMessage>,
    /// The metadata records, `(name, key/values)`, in file order.
    pub metadata: Vec<(String, BTreeMap<String, String>)>,
    /// `None` for a finished file; what was found at the end of a cut one.
    pub truncated: Option<String>,
}

/// Reads every message of the MCAP file at `path`, in file order. A file
/// that is not MCAP, or damaged other than by a clean truncation, is an
/// error naming it.
pub fn read_raw(path: impl AsRef<Path>) -> Result<RawRecording, DatasetError> {
    let path = path.as_ref().to_path_buf();
    let bytes = std::fs::read(&path).map_err(|source| DatasetError::Io {
        path: path.clone(),
        action: "read the file",
        source,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(DatasetError::NotMcap { path });
    }
    let finished = bytes.ends_with(mcap::MAGIC) && mcap::read::footer(&bytes).is_ok();
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, (String, String, String)> = HashMap::new();
    let mut messages = Vec::new();
    let mut metadata = Vec::new();
    let mut truncated = None;
    for record in Records::new(&bytes) {
        let record = match record {
            Ok(r) => r,
            Err(e) if finished => {
                return Err(DatasetError::Corrupt {
                    path,
                    recovered: 0,
                    detail: e.to_string(),
                })
            }
            Err(e) => {
                truncated = Some(format!(
                    "the file ends early ({e}), after {} messages",
                    messages.len()
                ));
                break;
            }
        };
        match record {
            Record::Schema { header, .. } => {
                schemas.insert(header.id, header.name);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).cloned().unwrap_or_default();
                channels.insert(c.id, (c.topic, schema, c.message_encoding));
            }
            Record::Message { header, data } => {
                let Some((topic, schema, encoding)) = channels.get(&header.channel_id) else {
                    return Err(DatasetError::Corrupt {
                        path,
                        recovered: 0,
                        detail: format!(
                            "message {} is on channel {}, which was never declared",
                            header.sequence, header.channel_id
                        ),
                    });
                };
                messages.push(RawMessage {
                    topic: topic.clone(),
                    schema: schema.clone(),
                    encoding: encoding.clone(),
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    sequence: header.sequence,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) => metadata.push((m.name, m.metadata)),
            _ => {}
        }
    }
    if truncated.is_none() && !finished {
        truncated = Some(format!(
            "the file has no footer, after {} messages",
            messages.len()
        ));
    }
    Ok(RawRecording {
        path,
        messages,
        metadata,
        truncated,
    })
}
