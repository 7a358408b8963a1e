//! A campaign's MCAP file: a dataset (`paul.dataset` metadata, samples on
//! `<ns>/dataset/sample`) plus what resuming it needs: the request as a
//! `paul.campaign` metadata record and the discarded indices as
//! `paul.CampaignEvent` messages, and beside each sample the live view's
//! scene (`paul_common::scene`: the measured pose and arm, the cameras'
//! transforms), so the file opens in Foxglove with the rig's layout. Every
//! write is flushed, so a killed recorder loses at most the sample in flight.
//! Plain and synchronous.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use paul_common::dataset::{
    read_raw, Channel, DatasetError, DatasetInfo, RawChannel, RecordingSummary, RecordingWriter,
    WriterOptions, DATASET_METADATA, DATASET_SAMPLE_SCHEMA,
};
use paul_common::msg::{CampaignEvent, CampaignRequest, DatasetSample};
use paul_common::scene::{self, RigGeometry, SceneBuilder};
use paul_common::Keys;

use crate::RecorderError;

/// Name of the metadata record holding the campaign request.
pub const CAMPAIGN_METADATA: &str = "paul.campaign";
/// Schema name of campaign events.
pub const CAMPAIGN_EVENT_SCHEMA: &str = "paul.CampaignEvent";

const EVENT_JSON_SCHEMA: &str = r#"{"title":"paul.CampaignEvent","description":"A campaign's discarded index or (re)started run","type":"object","properties":{"event":{"type":"string","enum":["discarded","run"]},"index":{"type":"integer"},"reason":{"type":"string"},"stamp_ns":{"type":"integer"},"time_scale":{"type":"number"}},"required":["event","stamp_ns"]}"#;

/// What a campaign file holds so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    pub request: CampaignRequest,
    pub info: DatasetInfo,
    pub samples: Vec<DatasetSample>,
    pub events: Vec<CampaignEvent>,
    /// Whether the file had been cut short (a killed recorder).
    pub truncated: bool,
}

/// A campaign file being written.
pub struct CampaignFile {
    writer: RecordingWriter,
    samples: Channel<DatasetSample>,
    events: RawChannel,
    scene: SceneBuilder,
    /// The scene's channels, by topic, added as they first come.
    scene_channels: HashMap<String, RawChannel>,
}

fn bad(path: &Path, what: impl std::fmt::Display) -> RecorderError {
    RecorderError::Refused(format!("{}: {what}", path.display()))
}

impl CampaignFile {
    /// Creates a new campaign file (refusing to replace an existing one).
    pub fn create(
        path: &Path,
        info: &DatasetInfo,
        request: &CampaignRequest,
        sample_topic: &str,
        event_topic: &str,
    ) -> Result<Self, RecorderError> {
        let mut writer = RecordingWriter::create_new(path, WriterOptions::default())?;
        writer.write_metadata(DATASET_METADATA, info.to_metadata())?;
        let text = serde_json::to_string(request).map_err(|e| bad(path, e))?;
        let meta = BTreeMap::from([("request".to_owned(), text)]);
        writer.write_metadata(CAMPAIGN_METADATA, meta)?;
        let samples = writer.add_channel::<DatasetSample>(sample_topic)?;
        let schema = (
            CAMPAIGN_EVENT_SCHEMA,
            "jsonschema",
            EVENT_JSON_SCHEMA.as_bytes(),
        );
        let events = writer.add_raw_channel(event_topic, Some(schema), "json")?;
        writer.flush()?;
        let ns = sample_topic
            .strip_suffix("/dataset/sample")
            .unwrap_or(sample_topic);
        Ok(Self {
            writer,
            samples,
            events,
            scene: SceneBuilder::new(&Keys::new(ns), RigGeometry::default(), Vec::new()),
            scene_channels: HashMap::new(),
        })
    }

    /// Draws the scene with this builder (the rig file's geometry and
    /// calibration) instead of the default one.
    pub fn with_scene(mut self, scene: SceneBuilder) -> Self {
        self.scene = scene;
        self
    }

    pub fn path(&self) -> &Path {
        self.writer.path()
    }

    /// Writes and flushes one sample, its scene first.
    pub fn write_sample(&mut self, sample: &DatasetSample) -> Result<(), DatasetError> {
        for out in self.scene.on_sample(sample) {
            let Some(e) = scene::encode(&out.message) else {
                continue;
            };
            let channel = match self.scene_channels.get(&out.topic) {
                Some(c) => *c,
                None => {
                    let schema = (
                        e.schema_name.as_str(),
                        e.schema_encoding.as_str(),
                        e.schema_data.as_slice(),
                    );
                    let c = self.writer.add_raw_channel(
                        &out.topic,
                        Some(schema),
                        &e.message_encoding,
                    )?;
                    self.scene_channels.insert(out.topic.clone(), c);
                    c
                }
            };
            self.writer
                .write_raw(channel, out.stamp_ns, out.stamp_ns, &e.data)?;
        }
        self.writer.write(self.samples, sample)
    }

    /// Writes and flushes one event.
    pub fn write_event(&mut self, event: &CampaignEvent) -> Result<(), DatasetError> {
        let stamp = match event {
            CampaignEvent::Discarded { stamp_ns, .. } | CampaignEvent::Run { stamp_ns, .. } => {
                *stamp_ns
            }
        };
        let data = serde_json::to_vec(event).unwrap_or_default();
        self.writer.write_raw(self.events, stamp, stamp, &data)
    }

    /// Summary, footer, sync.
    pub fn finish(self) -> Result<RecordingSummary, DatasetError> {
        self.writer.finish()
    }

    /// Reads back what the campaign file at `path` holds.
    pub fn recover(path: &Path) -> Result<Recovered, RecorderError> {
        let raw = read_raw(path)?;
        let meta = |name: &str| {
            raw.metadata
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, m)| m.clone())
        };
        let request = meta(CAMPAIGN_METADATA)
            .and_then(|m| m.get("request").cloned())
            .ok_or_else(|| bad(path, "not a campaign file (no `paul.campaign` record)"))?;
        let request: CampaignRequest = serde_json::from_str(&request).map_err(|e| bad(path, e))?;
        let info = meta(DATASET_METADATA)
            .ok_or_else(|| bad(path, "no `paul.dataset` record"))
            .and_then(|m| DatasetInfo::from_metadata(&m).map_err(|e| bad(path, e)))?;
        let (mut samples, mut events) = (Vec::new(), Vec::new());
        for m in &raw.messages {
            if m.schema == DATASET_SAMPLE_SCHEMA {
                samples.push(serde_json::from_slice(&m.data).map_err(|e| bad(path, e))?);
            } else if m.schema == CAMPAIGN_EVENT_SCHEMA {
                events.push(serde_json::from_slice(&m.data).map_err(|e| bad(path, e))?);
            }
        }
        Ok(Recovered {
            request,
            info,
            samples,
            events,
            truncated: raw.truncated.is_some(),
        })
    }

    /// Continues the campaign of `path`: keeps the old file beside it as
    /// `<stem>.interrupted-N.mcap` (never overwritten), writes a new file at
    /// `path` holding everything recovered, and returns it for more.
    pub fn resume(
        path: &Path,
        sample_topic: &str,
        event_topic: &str,
    ) -> Result<(Self, Recovered), RecorderError> {
        let rec = Self::recover(path)?;
        let kept = set_aside(path)?;
        let mut file = match Self::create(path, &rec.info, &rec.request, sample_topic, event_topic)
        {
            Ok(f) => f,
            Err(e) => {
                // Put the old one back so nothing is lost.
                let _ = std::fs::rename(&kept, path);
                return Err(e);
            }
        };
        for e in &rec.events {
            file.write_event(e)?;
        }
        for s in &rec.samples {
            file.write_sample(s)?;
        }
        Ok((file, rec))
    }
}

/// Moves `path` to the first free `<stem>.interrupted-N.mcap`, never
/// replacing a file (a hard link then an unlink: no race with another writer).
fn set_aside(path: &Path) -> Result<PathBuf, RecorderError> {
    let stem = path.with_extension("");
    for n in 1..10_000 {
        let mut name = stem.as_os_str().to_owned();
        name.push(format!(".interrupted-{n}.mcap"));
        let target = PathBuf::from(name);
        match std::fs::hard_link(path, &target) {
            Ok(()) => {
                std::fs::remove_file(path).map_err(|e| bad(path, e))?;
                return Ok(target);
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(bad(path, format!("cannot keep the old file: {e}"))),
        }
    }
    Err(bad(path, "too many interrupted copies beside it"))
}

#[cfg(test)]
#[path = "file_tests.rs"]
mod tests;
