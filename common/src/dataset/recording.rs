//! [`RecordingWriter`]: an MCAP file of JSON channels, one per zenoh key,
//! flushed often enough that a killed writer loses at most what was in flight.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::marker::PhantomData;
use std::num::NonZeroU32;
use std::path::{Path, PathBuf};

use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde_json::Value;

use super::{DatasetError, JsonMessage};

/// How a recording is written.
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// End the chunk (and flush to the OS) after this many messages. `1`, the
    /// default, loses at most the message being written when the process is
    /// killed; larger values trade that for fewer, better-compressed chunks.
    pub flush_every: NonZeroU32,
    /// Chunk compression; zstd by default. Every MCAP reader (Python `mcap`,
    /// the `mcap` CLI, Foxglove) reads zstd and lz4.
    pub compression: Option<Compression>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            flush_every: NonZeroU32::MIN,
            compression: Some(Compression::Zstd),
        }
    }
}

/// A channel of a [`RecordingWriter`] that carries messages of type `T`.
#[derive(Debug)]
pub struct Channel<T> {
    id: u16,
    _message: PhantomData<fn(&T)>,
}

impl<T> Clone for Channel<T> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<T> Copy for Channel<T> {}

/// A channel of a [`RecordingWriter`] that carries raw bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RawChannel(u16);

/// What [`RecordingWriter::finish`] wrote.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordingSummary {
    pub path: PathBuf,
    /// Messages over all channels.
    pub messages: u64,
    pub chunks: u32,
    /// File size, bytes.
    pub bytes: u64,
}

/// An MCAP recording being written. Call [`finish`](Self::finish) and check
/// its result: only then does the file have its summary and index. Dropping
/// the writer without it still tries to finish the file, but cannot report
/// a failure (it logs a warning).
pub struct RecordingWriter {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    path: PathBuf,
    topics: HashMap<u16, String>,
    sequences: HashMap<u16, u32>,
    flush_every: u32,
    unflushed: u32,
    messages: u64,
}

impl RecordingWriter {
    /// Creates (or truncates) the MCAP file at `path`.
    pub fn create(path: impl AsRef<Path>, options: WriterOptions) -> Result<Self, DatasetError> {
        let path = path.as_ref().to_path_buf();
        let file = File::create(&path).map_err(|source| DatasetError::Io {
            path: path.clone(),
            action: "create the file",
            source,
        })?;
        Self::from_file(file, path, options)
    }

    /// Creates the MCAP file at `path`, refusing to replace an existing one
    /// (an [`DatasetError::Io`] of kind `AlreadyExists`): a recorder never
    /// overwrites an old recording.
    pub fn create_new(
        path: impl AsRef<Path>,
        options: WriterOptions,
    ) -> Result<Self, DatasetError> {
        let path = path.as_ref().to_path_buf();
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(&path)
            .map_err(|source| DatasetError::Io {
                path: path.clone(),
                action: "create the file (it must not exist yet)",
                source,
            })?;
        Self::from_file(file, path, options)
    }

    fn from_file(file: File, path: PathBuf, options: WriterOptions) -> Result<Self, DatasetError> {
        let writer = WriteOptions::new()
            .compression(options.compression)
            // Chunks here are small and frequent: no worker threads.
            .compression_threads(0)
            .create(BufWriter::new(file))
            .map_err(|source| DatasetError::Write {
                path: path.clone(),
                action: "start the file",
                source,
            })?;
        Ok(Self {
            writer: Some(writer),
            path,
            topics: HashMap::new(),
            sequences: HashMap::new(),
            flush_every: options.flush_every.get(),
            unflushed: 0,
            messages: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Messages written so far, over all channels.
    pub fn messages_written(&self) -> u64 {
        self.messages
    }

    fn inner(&mut self) -> &mut mcap::Writer<BufWriter<File>> {
        self.writer
            .as_mut()
            .expect("the writer is only taken by finish(), which consumes self")
    }

    fn mcap_err(&self, action: &'static str) -> impl FnOnce(mcap::McapError) -> DatasetError {
        let path = self.path.clone();
        move |source| DatasetError::Write {
            path,
            action,
            source,
        }
    }

    /// Adds a channel on `topic` (the zenoh key its messages are published
    /// on) with `T`'s schema, message encoding `json`.
    pub fn add_channel<T: JsonMessage>(&mut self, topic: &str) -> Result<Channel<T>, DatasetError> {
        let schema = serde_json::to_vec(&T::json_schema()).expect("a JSON value serialises");
        let err = self.mcap_err("add a schema");
        let schema_id = self
            .inner()
            .add_schema(T::SCHEMA_NAME, "jsonschema", &schema)
            .map_err(err)?;
        let err = self.mcap_err("add a channel");
        let id = self
            .inner()
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
            .map_err(err)?;
        self.topics.insert(id, topic.to_owned());
        Ok(Channel {
            id,
            _message: PhantomData,
        })
    }

    /// Adds a channel on `topic` whose messages are written as raw bytes
    /// ([`write_raw`](Self::write_raw)): for a recorder that stores what it
    /// received as it was. `schema` is `(name, encoding, data)`, or `None` for
    /// a schemaless channel; `message_encoding` is e.g. `json`.
    pub fn add_raw_channel(
        &mut self,
        topic: &str,
        schema: Option<(&str, &str, &[u8])>,
        message_encoding: &str,
    ) -> Result<RawChannel, DatasetError> {
        let schema_id = match schema {
            Some((name, encoding, data)) => {
                let err = self.mcap_err("add a schema");
                self.inner().add_schema(name, encoding, data).map_err(err)?
            }
            None => 0,
        };
        let err = self.mcap_err("add a channel");
        let id = self
            .inner()
            .add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
            .map_err(err)?;
        self.topics.insert(id, topic.to_owned());
        Ok(RawChannel(id))
    }

    /// Writes `data` as it is on a raw channel, with log time `log_time_ns`
    /// and publish time `publish_time_ns`.
    pub fn write_raw(
        &mut self,
        channel: RawChannel,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), DatasetError> {
        let sequence = self.sequences.entry(channel.0).or_insert(0);
        let header = MessageHeader {
            channel_id: channel.0,
            sequence: *sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        *sequence = sequence.wrapping_add(1);
        let err = self.mcap_err("write a message");
        self.inner()
            .write_to_known_channel(&header, data)
            .map_err(err)?;
        self.messages += 1;
        self.unflushed += 1;
        if self.unflushed >= self.flush_every {
            self.flush()?;
        }
        Ok(())
    }

    /// Writes a metadata record (e.g. what a recording session was) and
    /// flushes it.
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: BTreeMap<String, String>,
    ) -> Result<(), DatasetError> {
        let record = Metadata {
            name: name.to_owned(),
            metadata,
        };
        let err = self.mcap_err("write a metadata record");
        self.inner().write_metadata(&record).map_err(err)?;
        self.flush()
    }

    /// Writes `message` on `channel` with log time and publish time both its
    /// stamp: for data whose stamp is the instant it describes and whose
    /// stamps increase (dataset samples).
    pub fn write<T: JsonMessage>(
        &mut self,
        channel: Channel<T>,
        message: &T,
    ) -> Result<(), DatasetError> {
        self.write_at(channel, message.stamp_ns(), message)
    }

    /// Writes `message` on `channel` with log time `log_time_ns` (when the
    /// recorder received it) and publish time its stamp.
    pub fn write_at<T: JsonMessage>(
        &mut self,
        channel: Channel<T>,
        log_time_ns: u64,
        message: &T,
    ) -> Result<(), DatasetError> {
        let topic = self.topics.get(&channel.id).cloned().unwrap_or_default();
        let value = serde_json::to_value(message).map_err(|e| DatasetError::Encode {
            path: self.path.clone(),
            topic: topic.clone(),
            detail: e.to_string(),
        })?;
        // serde_json writes a NaN or infinity as `null`, which no reader
        // would take back as a number: refuse it here, naming the field.
        if let Some(field) = first_null(&value, "$") {
            return Err(DatasetError::Encode {
                path: self.path.clone(),
                topic,
                detail: format!("{field} is not a finite number (JSON has no NaN or infinity)"),
            });
        }
        let data = serde_json::to_vec(&value).expect("a JSON value serialises");
        let sequence = self.sequences.entry(channel.id).or_insert(0);
        let header = MessageHeader {
            channel_id: channel.id,
            sequence: *sequence,
            log_time: log_time_ns,
            publish_time: message.stamp_ns(),
        };
        *sequence = sequence.wrapping_add(1);
        let err = self.mcap_err("write a message");
        self.inner()
            .write_to_known_channel(&header, &data)
            .map_err(err)?;
        self.messages += 1;
        self.unflushed += 1;
        if self.unflushed >= self.flush_every {
            self.flush()?;
        }
        Ok(())
    }

    /// Ends the current chunk and hands everything written to the OS, so a
    /// reader can recover it even if this process dies now.
    pub fn flush(&mut self) -> Result<(), DatasetError> {
        let err = self.mcap_err("flush");
        self.inner().flush().map_err(err)?;
        self.unflushed = 0;
        Ok(())
    }

    /// Writes the summary section and footer, flushes and syncs the file.
    pub fn finish(mut self) -> Result<RecordingSummary, DatasetError> {
        let mut writer = self.writer.take().expect("finish() runs once");
        let summary = writer
            .finish()
            .map_err(self.mcap_err("write the summary"))?;
        let io_err = |action| {
            let path = self.path.clone();
            move |source| DatasetError::Io {
                path,
                action,
                source,
            }
        };
        let file = writer
            .into_inner()
            .into_inner()
            .map_err(|e| io_err("flush the file")(e.into_error()))?;
        file.sync_all().map_err(io_err("sync the file"))?;
        let bytes = file.metadata().map_err(io_err("stat the file"))?.len();
        let stats = summary.stats.unwrap_or_default();
        Ok(RecordingSummary {
            path: self.path.clone(),
            messages: stats.message_count,
            chunks: stats.chunk_count,
            bytes,
        })
    }
}

impl Drop for RecordingWriter {
    fn drop(&mut self) {
        if let Some(mut writer) = self.writer.take() {
            tracing::warn!(
                path = %self.path.display(),
                "recording dropped without finish(); finishing it now, errors unchecked"
            );
            let _ = writer.finish();
        }
    }
}

/// The JSON path of the first `null` in `value`, if any.
fn first_null(value: &Value, at: &str) -> Option<String> {
    match value {
        Value::Null => Some(at.to_owned()),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .find_map(|(i, v)| first_null(v, &format!("{at}[{i}]"))),
        Value::Object(fields) => fields
            .iter()
            .find_map(|(k, v)| first_null(v, &format!("{at}.{k}"))),
        _ => None,
    }
}
