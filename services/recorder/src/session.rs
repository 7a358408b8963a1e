//! One recording session: messages of any keys into MCAP files, split by size
//! or duration, flushed at least once a second so a killed recorder loses at
//! most the last second, each new file a name never used before (an old
//! recording is never overwritten). Plain and synchronous: the caller passes
//! the clock.

use std::collections::HashMap;
use std::num::NonZeroU32;
use std::path::{Path, PathBuf};

use paul_common::dataset::{
    DatasetError, RawChannel, RecordingSummary, RecordingWriter, WriterOptions,
};

use paul_common::scene::SceneBuilder;

use crate::channels::{self, Incoming, Schema};

/// When to start a new file and how often to flush.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitPolicy {
    /// Start a new file once this many bytes are written.
    pub max_bytes: Option<u64>,
    /// Start a new file after this long, ns.
    pub max_duration_ns: Option<u64>,
    /// Flush (end the chunk) at least this often while messages come, ns.
    pub flush_interval_ns: u64,
}

impl Default for SplitPolicy {
    fn default() -> Self {
        Self {
            max_bytes: None,
            max_duration_ns: None,
            flush_interval_ns: 1_000_000_000,
        }
    }
}

struct OpenFile {
    writer: RecordingWriter,
    channels: HashMap<(String, String), RawChannel>,
    opened_ns: u64,
    last_flush_ns: u64,
    unflushed: u64,
    /// Bytes handed to the writer (payloads), a lower bound of the file size.
    bytes: u64,
}

/// A recording being written.
pub struct Session {
    ns: String,
    /// The live view's scene, written beside what was received.
    scene: SceneBuilder,
    prefix: PathBuf,
    policy: SplitPolicy,
    next_part: u32,
    current: Option<OpenFile>,
    files: Vec<PathBuf>,
    finished: Vec<RecordingSummary>,
    messages: u64,
}

/// The file names a prefix gives, in order: `<prefix>.mcap`, then
/// `<prefix>-001.mcap`, `<prefix>-002.mcap`, ...
pub fn part_path(prefix: &Path, part: u32) -> PathBuf {
    let mut name = prefix.as_os_str().to_owned();
    if part > 0 {
        name.push(format!("-{part:03}"));
    }
    name.push(".mcap");
    PathBuf::from(name)
}

/// `out` without its `.mcap` extension.
pub fn prefix_of(out: &Path) -> PathBuf {
    match out.extension() {
        Some(e) if e == "mcap" => out.with_extension(""),
        _ => out.to_path_buf(),
    }
}

impl Session {
    /// Opens the first file of a recording at `prefix` (see [`part_path`]),
    /// skipping every name already taken; `ns` is the rig's namespace.
    pub fn create(
        ns: &str,
        prefix: impl Into<PathBuf>,
        policy: SplitPolicy,
        now_ns: u64,
    ) -> Result<Self, DatasetError> {
        let mut s = Self {
            ns: ns.to_owned(),
            scene: SceneBuilder::new(
                &paul_common::Keys::new(ns),
                paul_common::scene::RigGeometry::default(),
                Vec::new(),
            ),
            prefix: prefix.into(),
            policy,
            next_part: 0,
            current: None,
            files: Vec::new(),
            finished: Vec::new(),
            messages: 0,
        };
        s.open_next(now_ns)?;
        Ok(s)
    }

    /// Draws the scene with this builder (the rig file's geometry and
    /// calibration) instead of the default one.
    pub fn with_scene(mut self, scene: SceneBuilder) -> Self {
        self.scene = scene;
        self
    }

    fn open_next(&mut self, now_ns: u64) -> Result<(), DatasetError> {
        let options = WriterOptions {
            flush_every: NonZeroU32::MAX,
            ..WriterOptions::default()
        };
        loop {
            let path = part_path(&self.prefix, self.next_part);
            self.next_part += 1;
            match RecordingWriter::create_new(&path, options.clone()) {
                Ok(writer) => {
                    self.files.push(path);
                    self.current = Some(OpenFile {
                        writer,
                        channels: HashMap::new(),
                        opened_ns: now_ns,
                        last_flush_ns: now_ns,
                        unflushed: 0,
                        bytes: 0,
                    });
                    return Ok(());
                }
                Err(DatasetError::Io { source, .. })
                    if source.kind() == std::io::ErrorKind::AlreadyExists
                        && self.next_part < 100_000 => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// Every file of the recording so far, the current one last.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// Messages written over all files.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Bytes on disk over all files (the current one as far as flushed).
    pub fn bytes(&self) -> u64 {
        let done: u64 = self.finished.iter().map(|s| s.bytes).sum();
        let current = self
            .current
            .as_ref()
            .and_then(|f| std::fs::metadata(f.writer.path()).ok())
            .map(|m| m.len())
            .unwrap_or(0);
        done + current
    }

    /// Writes what `msg` becomes (see [`channels::records`]); splits first
    /// when the current file is full or old enough; flushes when the last
    /// flush is a second old, and after every dataset sample.
    pub fn write(&mut self, msg: &Incoming, now_ns: u64) -> Result<(), DatasetError> {
        if self.split_due(now_ns) {
            self.split(now_ns)?;
        }
        let mut records = channels::records(&self.ns, msg);
        records.extend(channels::scene_records(&mut self.scene, &self.ns, msg));
        let is_sample = records
            .iter()
            .any(|r| r.schema.name == paul_common::dataset::DATASET_SAMPLE_SCHEMA);
        let Some(file) = self.current.as_mut() else {
            return Ok(());
        };
        for r in &records {
            let key = (r.topic.clone(), r.schema.name.clone());
            let channel = match file.channels.get(&key) {
                Some(c) => *c,
                None => {
                    let c = add_channel(&mut file.writer, &r.topic, &r.schema)?;
                    file.channels.insert(key, c);
                    c
                }
            };
            file.writer
                .write_raw(channel, msg.received_ns, r.publish_ns, &r.data)?;
            file.bytes += r.data.len() as u64;
            file.unflushed += 1;
            self.messages += 1;
        }
        if is_sample {
            self.flush(now_ns)?;
        } else {
            self.tick(now_ns)?;
        }
        Ok(())
    }

    /// Flushes when something is unflushed and the last flush is
    /// `flush_interval` old. Call it periodically while idle too.
    pub fn tick(&mut self, now_ns: u64) -> Result<(), DatasetError> {
        let due = self.current.as_ref().is_some_and(|f| {
            f.unflushed > 0
                && now_ns.saturating_sub(f.last_flush_ns) >= self.policy.flush_interval_ns
        });
        if due {
            self.flush(now_ns)?;
        }
        Ok(())
    }

    /// Ends the current chunk now.
    pub fn flush(&mut self, now_ns: u64) -> Result<(), DatasetError> {
        if let Some(f) = self.current.as_mut() {
            f.writer.flush()?;
            f.last_flush_ns = now_ns;
            f.unflushed = 0;
        }
        Ok(())
    }

    fn split_due(&self, now_ns: u64) -> bool {
        let Some(f) = self.current.as_ref() else {
            return false;
        };
        let by_size = self.policy.max_bytes.is_some_and(|m| f.bytes >= m);
        let by_time = self
            .policy
            .max_duration_ns
            .is_some_and(|d| now_ns.saturating_sub(f.opened_ns) >= d);
        (by_size || by_time) && f.writer.messages_written() > 0
    }

    fn split(&mut self, now_ns: u64) -> Result<(), DatasetError> {
        if let Some(f) = self.current.take() {
            self.finished.push(f.writer.finish()?);
        }
        self.open_next(now_ns)
    }

    /// Finishes the current file (summary, footer, sync); returns every
    /// file's summary.
    pub fn finish(mut self) -> Result<Vec<RecordingSummary>, DatasetError> {
        if let Some(f) = self.current.take() {
            self.finished.push(f.writer.finish()?);
        }
        Ok(std::mem::take(&mut self.finished))
    }
}

fn add_channel(
    writer: &mut RecordingWriter,
    topic: &str,
    schema: &Schema,
) -> Result<RawChannel, DatasetError> {
    let s = (!schema.name.is_empty()).then_some((
        schema.name.as_str(),
        schema.encoding.as_str(),
        schema.data.as_slice(),
    ));
    writer.add_raw_channel(topic, s, &schema.message_encoding)
}

#[cfg(test)]
#[path = "session_tests.rs"]
mod tests;
