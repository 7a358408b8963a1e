//! `paulctl replay F.mcap [--rate R] [--loop] [--keys …] [--start S]
//! [--namespace NS]`: republishes a recording's messages on their keys with
//! their recorded timing, as `rosbag2 play` does (the solver can be fed from
//! it). A recording made under another rig's namespace is mapped onto this
//! rig's with `--namespace`, and one that would reach nobody here says so.
//! Foxglove views the recorder derives (`foxglove.PoseInFrame`) are not
//! republished; images go back out as JPEG. The first message waits (up to
//! 3 s) until every key has a subscriber, and the keys that have none are
//! named. A file that is not MCAP, or whose topics are not zenoh keys (a
//! foreign recording), is an error naming it.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use paul_common::dataset::foxglove::{
    CompressedImage, COMPRESSED_IMAGE_SCHEMA, POSE_IN_FRAME_SCHEMA,
};
use paul_common::dataset::{read_raw, RawMessage};
use paul_common::runner::ServiceArgs;
use paul_common::session::{self, Participant};
use paul_common::LoadedConfig;
use zenoh::bytes::Encoding;
use zenoh::key_expr::KeyExpr;

/// `paulctl replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// The recording.
    pub file: PathBuf,
    /// Playback speed (2 = twice as fast).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start again at the end, until interrupted.
    #[arg(long = "loop")]
    pub repeat: bool,
    /// Only messages on keys matching these key expressions.
    #[arg(long, num_args = 1..)]
    pub keys: Vec<String>,
    /// Skip the first S seconds of the recording.
    #[arg(long, default_value_t = 0.0)]
    pub start: f64,
    /// The recording's namespace, when it is another rig's: its keys
    /// `NS/...` go out as `<this rig's namespace>/...` (the shipped
    /// `recordings/sim-paul-1200.mcap` was recorded under `pproto`). Keys
    /// outside `NS/` go out as recorded; `--keys` filters the mapped keys.
    #[arg(long, value_name = "NS")]
    pub namespace: Option<String>,
}

/// A recording's namespace mapped onto a rig's: `from/...` becomes `to/...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Rename {
    pub from: String,
    pub to: String,
}

impl Rename {
    /// `topic` under the rig's namespace, or as it is when outside `from`.
    pub fn apply(&self, topic: &str) -> String {
        match topic.strip_prefix(self.from.as_str()) {
            Some(rest) if rest.is_empty() || rest.starts_with('/') => format!("{}{rest}", self.to),
            _ => topic.to_owned(),
        }
    }
}

/// What a replay sends.
pub struct Plan {
    /// The messages, in log-time order, with what to publish; each
    /// message's topic is the key it goes out on (after the rename).
    pub messages: Vec<(RawMessage, Vec<u8>, Encoding)>,
    /// The namespaces (first key chunks) of the keys of every message from
    /// `start_s` on, after the rename and before `--keys`.
    pub namespaces: BTreeSet<String>,
}

impl Plan {
    /// The recording's namespaces when none is `ns`: a recording that
    /// would reach nobody on this rig.
    pub fn foreign_namespaces(&self, ns: &str) -> Vec<&str> {
        if self.namespaces.contains(ns) {
            Vec::new()
        } else {
            self.namespaces.iter().map(String::as_str).collect()
        }
    }
}

/// What replaying `file` sends: its messages from `start_s` on, on keys
/// matching `keys`, mapped by `rename`.
pub fn plan(
    file: &std::path::Path,
    keys: &[String],
    start_s: f64,
    rename: Option<&Rename>,
) -> anyhow::Result<Plan> {
    let rec = read_raw(file)?;
    if let Some(t) = &rec.truncated {
        eprintln!(
            "paulctl: {}: {t}; replaying what was recovered",
            file.display()
        );
    }
    let filters = keys
        .iter()
        .map(|k| KeyExpr::try_from(k.clone()).map_err(|e| anyhow::anyhow!("--keys: `{k}`: {e}")))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut out = Vec::new();
    let mut namespaces = BTreeSet::new();
    let t0 = rec
        .messages
        .iter()
        .map(|m| m.log_time_ns)
        .min()
        .unwrap_or(0);
    let from = t0 + (start_s.max(0.0) * 1e9) as u64;
    for mut m in rec.messages {
        if m.schema == POSE_IN_FRAME_SCHEMA || m.log_time_ns < from {
            continue;
        }
        if let Some(r) = rename {
            m.topic = r.apply(&m.topic);
        }
        namespaces.insert(m.topic.split('/').next().unwrap_or_default().to_owned());
        let key = KeyExpr::try_from(m.topic.clone()).map_err(|_| {
            anyhow::anyhow!(
                "{}: topic `{}` is not a zenoh key: not a recording of this rig",
                file.display(),
                m.topic
            )
        })?;
        if !filters.is_empty() && !filters.iter().any(|f| f.intersects(&key)) {
            continue;
        }
        let (data, enc) = if m.schema == COMPRESSED_IMAGE_SCHEMA {
            let img: CompressedImage = serde_json::from_slice(&m.data)
                .with_context(|| format!("{}: a bad image on {}", file.display(), m.topic))?;
            (img.data, Encoding::IMAGE_JPEG)
        } else if m.encoding == "json" {
            (m.data.clone(), Encoding::APPLICATION_JSON)
        } else if m.encoding == "cdr" || m.encoding == "ros1" || m.encoding == "protobuf" {
            anyhow::bail!(
                "{}: channel `{}` is {} encoded: a foreign recording, not one of this rig",
                file.display(),
                m.topic,
                m.encoding
            );
        } else {
            (m.data.clone(), Encoding::from(m.encoding.clone()))
        };
        out.push((m, data, enc));
    }
    out.sort_by_key(|(m, _, _)| m.log_time_ns);
    Ok(Plan {
        messages: out,
        namespaces,
    })
}

/// How long the player waits for each key's subscribers (a new peer's
/// declarations take a moment to meet) before the first message.
const SUBSCRIBER_WAIT: Duration = Duration::from_secs(3);

/// Waits until every publisher has a matching subscriber, for at most
/// `within`; the keys nobody subscribes to by then, sorted.
async fn await_subscribers(
    publishers: &HashMap<String, zenoh::pubsub::Publisher<'static>>,
    within: Duration,
) -> Vec<String> {
    let deadline = Instant::now() + within;
    loop {
        let mut unheard = Vec::new();
        for (key, p) in publishers {
            if !p.matching_status().await.is_ok_and(|m| m.matching()) {
                unheard.push(key.clone());
            }
        }
        if unheard.is_empty() || Instant::now() >= deadline {
            unheard.sort();
            return unheard;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Runs `paulctl replay`.
pub async fn run(a: ReplayArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(
        a.rate.is_finite() && a.rate > 0.0,
        "--rate: expected a positive number, got {}",
        a.rate
    );
    let ns = &cfg.rig.rig.namespace;
    let rename = match &a.namespace {
        Some(from)
            if from.is_empty()
                || from.contains(['*', '$'])
                || KeyExpr::try_from(from.clone()).is_err() =>
        {
            anyhow::bail!(
                "--namespace: `{from}` is not a namespace (one or more key chunks, no wildcards)"
            )
        }
        Some(from) => Some(Rename {
            from: from.clone(),
            to: ns.clone(),
        }),
        None => None,
    };
    let plan = plan(&a.file, &a.keys, a.start, rename.as_ref())?;
    let foreign = plan.foreign_namespaces(ns);
    if plan.messages.is_empty() {
        match foreign.first() {
            Some(other) if !a.keys.is_empty() => anyhow::bail!(
                "{}: no messages on --keys {}: the recording's keys are under `{other}`, not this \
                 rig's `{ns}` (add --namespace {other} to replay them onto this rig)",
                a.file.display(),
                a.keys.join(" ")
            ),
            _ => anyhow::bail!("{}: no messages to replay", a.file.display()),
        }
    }
    if !foreign.is_empty() {
        eprintln!(
            "paulctl: {} was recorded under {}, not this rig's namespace `{ns}`: nothing of this \
             rig will hear it; to replay it onto this rig, add --namespace {}",
            a.file.display(),
            foreign
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", "),
            foreign[0]
        );
    }
    let plan = plan.messages;
    let session = session::open(cfg, Participant::Tool, &a.service.zenoh)
        .await
        .context("joining the rig's zenoh network")?;
    let mut publishers = HashMap::new();
    for (m, _, _) in &plan {
        if !publishers.contains_key(&m.topic) {
            let p = session
                .declare_publisher(m.topic.clone())
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .await
                .map_err(|e| anyhow::anyhow!("publishing on {}: {e}", m.topic))?;
            publishers.insert(m.topic.clone(), p);
        }
    }
    let unheard = await_subscribers(&publishers, SUBSCRIBER_WAIT).await;
    if !unheard.is_empty() {
        eprintln!(
            "paulctl: nobody subscribes to {} yet; replaying anyway",
            unheard.join(", ")
        );
    }
    let mut sent = 0u64;
    loop {
        let t0 = plan[0].0.log_time_ns;
        let start = Instant::now();
        for (m, data, enc) in &plan {
            let due = Duration::from_secs_f64((m.log_time_ns - t0) as f64 / 1e9 / a.rate);
            if let Some(wait) = due.checked_sub(start.elapsed()) {
                tokio::time::sleep(wait).await;
            }
            publishers[&m.topic]
                .put(data.clone())
                .encoding(enc.clone())
                .await
                .map_err(|e| anyhow::anyhow!("publishing on {}: {e}", m.topic))?;
            sent += 1;
        }
        if !a.repeat {
            break;
        }
    }
    // Let the last messages leave before the session closes.
    tokio::time::sleep(Duration::from_millis(300)).await;
    let _ = session.close().await;
    println!("replayed {sent} messages from {}", a.file.display());
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::dataset::{RecordingWriter, WriterOptions};

    /// A recording of two keys under `pproto`, one message each.
    fn recording(dir: &std::path::Path) -> std::path::PathBuf {
        let path = dir.join("other-rig.mcap");
        let mut w = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
        let a = w
            .add_raw_channel("pproto/dataset/sample", None, "json")
            .unwrap();
        let b = w
            .add_raw_channel("pproto/valves/state", None, "json")
            .unwrap();
        w.write_raw(a, 1_000, 1_000, b"{}").unwrap();
        w.write_raw(b, 2_000, 2_000, b"{}").unwrap();
        w.finish().unwrap();
        path
    }

    #[test]
    fn a_namespace_maps_onto_the_rigs_and_filters_see_the_mapped_keys() {
        let dir = tempfile::tempdir().unwrap();
        let file = recording(dir.path());
        let as_recorded = plan(&file, &[], 0.0, None).unwrap();
        assert_eq!(as_recorded.foreign_namespaces("paul"), vec!["pproto"]);
        let rename = Rename {
            from: "pproto".into(),
            to: "paul".into(),
        };
        let mapped = plan(&file, &["paul/dataset/**".into()], 0.0, Some(&rename)).unwrap();
        let topics: Vec<_> = mapped
            .messages
            .iter()
            .map(|(m, _, _)| m.topic.as_str())
            .collect();
        assert_eq!(topics, vec!["paul/dataset/sample"]);
        assert!(mapped.foreign_namespaces("paul").is_empty());
    }

    #[test]
    fn only_whole_chunks_of_the_namespace_are_mapped() {
        let r = Rename {
            from: "pproto".into(),
            to: "lab/arm2".into(),
        };
        assert_eq!(r.apply("pproto/beacon/pose"), "lab/arm2/beacon/pose");
        assert_eq!(r.apply("pprotoX/beacon/pose"), "pprotoX/beacon/pose");
        assert_eq!(r.apply("paul/beacon/pose"), "paul/beacon/pose");
    }
}
