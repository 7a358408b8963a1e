//! `paulctl record start|stop|status`: recordings of zenoh keys to MCAP by
//! the recorder service (`<ns>/recorder/control`), as `rosbag2 record`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::msg::{RecordControl, RecordStatus};
use paul_common::query::query;
use paul_common::runner::ServiceArgs;
use paul_common::session::{self, Participant};
use paul_common::{Keys, LoadedConfig};

/// `paulctl record`.
#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: RecordCmd,
}

/// What to do with recordings.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum RecordCmd {
    /// Record these key expressions (e.g. `paul/beacon/pose 'paul/camera/*/image'`).
    Start {
        /// Key expressions to record.
        #[arg(required = true)]
        keys: Vec<String>,
        /// Output file or prefix (default: `rec-<time>` in the recorder's folder).
        #[arg(short, long)]
        out: Option<PathBuf>,
        /// Start a new file past this many megabytes.
        #[arg(long)]
        split_mb: Option<f64>,
        /// Start a new file after this many seconds.
        #[arg(long)]
        split_s: Option<f64>,
        /// Print the JSON reply instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Stop the recording and finish its file.
    Stop {
        /// Print the JSON reply instead of text.
        #[arg(long)]
        json: bool,
    },
    /// What is being recorded.
    Status {
        /// Print the JSON reply instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// An absolute path, so the recorder (another process, another folder) finds it.
pub fn absolute(p: PathBuf) -> PathBuf {
    std::path::absolute(&p).unwrap_or(p)
}

/// Runs one `paulctl record` command.
pub async fn run(a: RecordArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let (req, json) = match a.cmd {
        RecordCmd::Start {
            keys,
            out,
            split_mb,
            split_s,
            json,
        } => {
            if let Some(mb) = split_mb.filter(|m| !(m.is_finite() && *m > 0.0)) {
                anyhow::bail!("--split-mb: expected a positive number, got {mb}");
            }
            let req = RecordControl::Start {
                keys,
                out: out.map(absolute),
                split_bytes: split_mb.map(|m| (m * 1e6) as u64),
                split_s,
            };
            (req, json)
        }
        RecordCmd::Stop { json } => (RecordControl::Stop, json),
        RecordCmd::Status { json } => (RecordControl::Status, json),
    };
    let session = session::open(cfg, Participant::Tool, &a.service.zenoh)
        .await
        .context("joining the rig's zenoh network")?;
    let key = Keys::new(cfg.rig.rig.namespace.clone()).recorder_control();
    let result = query::<RecordStatus>(&session, &key, &req, Duration::from_secs(30)).await;
    let _ = session.close().await;
    let s = result?;
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        print!("{}", describe(&s));
    }
    Ok(ExitCode::SUCCESS)
}

/// The status in words.
pub fn describe(s: &RecordStatus) -> String {
    let mut out = format!(
        "{} {}: {} messages, {} bytes, keys {}\n",
        if s.recording {
            "recording"
        } else {
            "not recording"
        },
        s.id.as_deref().unwrap_or("-"),
        s.messages,
        s.bytes,
        s.keys.join(" ")
    );
    for f in &s.files {
        out.push_str(&format!("  {}\n", f.display()));
    }
    if let Some(e) = &s.error {
        out.push_str(&format!("stopped by an error: {e}\n"));
    }
    out
}
