//! `paulctl campaign start|status|stop|resume [--follow]`: sampling campaigns
//! run by the recorder service (`<ns>/recorder/campaign`), so they survive
//! the terminal; `--follow` draws the progress (rate, ETA, failures) from
//! `<ns>/recorder/progress` and exits non-zero if the campaign fails.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::msg::{
    CampaignControl, CampaignProgress, CampaignRequest, CampaignState, CampaignStatus,
    CampaignStrategy, PoseSource, Protocol,
};
use paul_common::query::query;
use paul_common::runner::ServiceArgs;
use paul_common::session::{self, Participant};
use paul_common::{Keys, LoadedConfig};

use crate::record::absolute;

/// `paulctl campaign`.
#[derive(Debug, clap::Args)]
pub struct CampaignArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: CampaignCmd,
}

/// Options every campaign command shares.
#[derive(Debug, Clone, clap::Args)]
pub struct Follow {
    /// Stay and show the progress until the campaign ends.
    #[arg(long)]
    pub follow: bool,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

/// What to do with campaigns.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum CampaignCmd {
    /// Start a campaign: times under the paper's rules, settled poses.
    Start {
        /// Time vectors to measure.
        #[arg(long)]
        samples: u64,
        /// Longest inflation time, ms (at most the rig's `[safety] budget_ms`).
        #[arg(long)]
        t_max_ms: f64,
        /// Seed of the uniform times (vector `i` depends on it and `i` alone).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// `uniform`: random times from the seed. `adaptive`: times the
        /// solver (`paul-solver`, running) suggests, a round at a time, where
        /// its model expects to learn most from the samples so far.
        #[arg(long, value_enum, default_value = "uniform")]
        strategy: CampaignStrategy,
        /// Output MCAP file (must not exist).
        #[arg(long)]
        out: PathBuf,
        /// Tip payload hung during the campaign, g (written into every sample; default: the rig's).
        #[arg(long)]
        payload_g: Option<f64>,
        /// `ours` (settled from the pose stream) or `paper` (the paper's host code: fixed pauses, everything exhausted 2 × 1500 ms between samples).
        #[arg(long, value_enum, default_value = "ours")]
        protocol: Protocol,
        /// Where each sample's pose comes from: `beacon` (the cameras) or, on the simulated rig, `truth`.
        #[arg(long, value_enum, default_value = "beacon")]
        pose_source: PoseSource,
        /// Dataset id (default: the file's stem).
        #[arg(long)]
        dataset: Option<String>,
        /// Give up after this long waiting for the gateway, the poses or the solver, s.
        #[arg(long)]
        wait_s: Option<f64>,
        #[command(flatten)]
        follow: Follow,
    },
    /// The current or last campaign.
    Status {
        #[command(flatten)]
        follow: Follow,
    },
    /// Stop the campaign (the arm back at zero, the file finished).
    Stop {
        #[command(flatten)]
        follow: Follow,
    },
    /// Continue the campaign of a file after a crash or a stop.
    Resume {
        /// The campaign file to continue (MCAP).
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        follow: Follow,
    },
}

/// Runs one `paulctl campaign` command.
pub async fn run(a: CampaignArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let (req, follow) = match a.cmd {
        CampaignCmd::Start {
            samples,
            t_max_ms,
            seed,
            strategy,
            out,
            payload_g,
            protocol,
            pose_source,
            dataset,
            wait_s,
            follow,
        } => {
            let request = CampaignRequest {
                samples,
                t_max_ms,
                seed,
                strategy,
                out: absolute(out),
                payload_g,
                protocol,
                pose_source,
                dataset,
                settle: None,
                wait_s,
            };
            (CampaignControl::Start { request }, follow)
        }
        CampaignCmd::Status { follow } => (CampaignControl::Status, follow),
        CampaignCmd::Stop { follow } => (CampaignControl::Stop, follow),
        CampaignCmd::Resume { out, follow } => {
            (CampaignControl::Resume { out: absolute(out) }, follow)
        }
    };
    let session = session::open(cfg, Participant::Tool, &a.service.zenoh)
        .await
        .context("joining the rig's zenoh network")?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    // Subscribe before asking, so no progress is missed.
    let progress = session.declare_subscriber(keys.recorder_progress()).await;
    let timeout = Duration::from_secs(120);
    let reply = query::<CampaignStatus>(&session, &keys.recorder_campaign(), &req, timeout).await;
    let code = match reply {
        Err(e) => Err(anyhow::Error::from(e)),
        Ok(CampaignStatus { campaign: None }) => {
            println!("no campaign has run since the recorder started");
            Ok(ExitCode::SUCCESS)
        }
        Ok(CampaignStatus { campaign: Some(p) }) => match (follow.follow, progress) {
            (true, Ok(sub)) => Ok(watch(p, &sub, follow.json).await),
            _ => {
                print_progress(&p, follow.json)?;
                Ok(exit_code(&p))
            }
        },
    };
    let _ = session.close().await;
    code
}

fn exit_code(p: &CampaignProgress) -> ExitCode {
    match p.state {
        CampaignState::Failed => ExitCode::FAILURE,
        _ => ExitCode::SUCCESS,
    }
}

fn print_progress(p: &CampaignProgress, json: bool) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(p)?);
    } else {
        println!("{}", describe(p));
    }
    Ok(())
}

/// One line about a campaign.
pub fn describe(p: &CampaignProgress) -> String {
    let mut s = format!(
        "campaign {} {:?} ({:?} times): {}/{} recorded, {} discarded, {} retried, {:.0} samples per rig-hour ({})",
        p.id,
        p.state,
        p.strategy,
        p.recorded,
        p.total,
        p.failures,
        p.retries,
        p.samples_per_rig_hour,
        p.out.display()
    );
    if let Some(w) = &p.waiting_for {
        s.push_str(&format!("; waiting for {w}"));
    }
    if let Some(e) = &p.error {
        s.push_str(&format!("; {e}"));
    }
    s
}

fn finished(p: &CampaignProgress) -> bool {
    matches!(
        p.state,
        CampaignState::Done | CampaignState::Failed | CampaignState::Stopped
    )
}

/// Shows the progress until the campaign ends; its exit status.
async fn watch(
    first: CampaignProgress,
    sub: &zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    json: bool,
) -> ExitCode {
    let bar = indicatif::ProgressBar::new(first.total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{bar:30}] {pos}/{len} ({per_sec}, eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    if json {
        bar.set_draw_target(indicatif::ProgressDrawTarget::hidden());
    }
    bar.set_prefix(first.id.clone());
    let mut last = first;
    let mut silent = 0;
    loop {
        bar.set_position(last.recorded + last.failures);
        bar.set_message(match &last.waiting_for {
            Some(w) => format!("waiting for {w}"),
            None => format!(
                "{} discarded, {:.0}/rig-h",
                last.failures, last.samples_per_rig_hour
            ),
        });
        if json {
            let _ = print_progress(&last, true);
        }
        if finished(&last) {
            break;
        }
        match tokio::time::timeout(Duration::from_secs(30), sub.recv_async()).await {
            Ok(Ok(s)) => {
                silent = 0;
                if let Ok(p) = serde_json::from_slice::<CampaignProgress>(&s.payload().to_bytes()) {
                    if p.id == last.id {
                        last = p;
                    }
                }
            }
            Ok(Err(_)) => break,
            Err(_) => {
                // Quiet for 2 minutes: the recorder is gone or stuck.
                silent += 1;
                if silent >= 4 {
                    bar.finish_and_clear();
                    eprintln!("paulctl: no progress from the recorder for 2 minutes; `paulctl campaign status` and `paulctl status`");
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    bar.finish_and_clear();
    if !json {
        println!("{}", describe(&last));
    }
    exit_code(&last)
}
