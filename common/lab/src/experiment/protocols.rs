//! `paulctl experiment protocols`: the recorder's two campaign protocols
//! measured on the same rig and seed, in one run (issue 9, step 3).
//!
//! `--protocol ours` (event-driven: set, settle from the pose stream, vent
//! until the gateway's estimates are empty, the next sample at once) against
//! `--protocol paper` (the paper's host code rebuilt: set, a fixed 1000 ms
//! pause, a snapshot, exhaust everything for 3000 ms, a 3000 ms rest). Every
//! campaign is run by the recorder itself (`<ns>/recorder/campaign`), so what
//! is measured is the protocol a dataset is recorded with:
//!
//! - throughput: the paper protocol records `--samples` samples; ours runs
//!   the same seed (the same time vectors, in the same order) for the same
//!   rig time: rig time per sample, samples per rig-hour;
//! - repeatability: the same `--repeat-vectors` time vectors measured
//!   `--repeats` times by each protocol (one campaign per repetition): the
//!   spread of each vector's positions about their mean; on the simulated
//!   rig also with its flow noise off (`<ns>/sim/control`), which leaves
//!   what the protocol itself adds: with the noise on, both spreads are the
//!   rig's flow noise, and their difference is within what a few dozen
//!   measurements resolve;
//! - accuracy at equal rig time: the paper's forward model (three nearest
//!   samples, inverse-distance weighted) built from each protocol's samples,
//!   scored on `--held-out` samples of another seed measured at rest;
//! - where the rig time goes: each campaign's timeline split by the
//!   simulated truth's bladder fills into filling, holding (settling or the
//!   capture pause), exhausting and at zero (when the simulated rig is there).

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use paul_common::dataset::read_dataset;
use paul_common::geometry::distance_mm;
use paul_common::motion::join_rig;
use paul_common::msg::{
    CampaignControl, CampaignProgress, CampaignRequest, CampaignState, CampaignStatus,
    CampaignStrategy, DatasetSample, PoseSource, Protocol, SimControl, SimFaults, SimTruth, Vec3,
};
use paul_common::query::query;
use paul_common::Keys;
use paul_kinematics::eval::times_of;
use paul_kinematics::Table;
use serde::Serialize;

use super::error::ensure_options;
use super::rig::pose_source_text;
use super::{progress, stats, Context, During, ExperimentError};
use crate::report::{Markdown, Series};

/// Options of this experiment.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Samples of the paper protocol's timed run; ours runs for as much rig time.
    #[arg(long, default_value_t = 60)]
    pub samples: u64,
    /// Time vectors of the repeatability test.
    #[arg(long, default_value_t = 10)]
    pub repeat_vectors: u64,
    /// How often each repeatability vector is measured, per protocol.
    #[arg(long, default_value_t = 5)]
    pub repeats: u64,
    /// Held-out samples (another seed, measured at rest) the forward models are scored on.
    #[arg(long, default_value_t = 40)]
    pub held_out: u64,
    /// Seed of the timed runs' time vectors; the repeatability vectors use
    /// seed + 1000, the held-out ones seed + 2000.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The two protocols, in report order.
const PROTOCOLS: [(Protocol, &str); 2] = [(Protocol::Ours, "ours"), (Protocol::Paper, "paper")];

/// Longest the recorder may stay silent during a campaign, wall.
const SILENT: Duration = Duration::from_secs(120);

/// Fill change that counts as filling or exhausting, ms-eq per truth step.
const FILL_EPS_MS: f64 = 0.01;

/// Rig time of a campaign split by what the bladders were doing, s.
#[derive(Debug, Clone, Copy, Default, Serialize, PartialEq)]
pub struct Phases {
    /// Some bladder's fill rising.
    pub filling_s: f64,
    /// Air held, nothing moving in or out: settling, or the capture pause.
    pub holding_s: f64,
    /// Some bladder's fill falling.
    pub exhausting_s: f64,
    /// Every bladder empty: settling at rest, or the fixed pauses at zero.
    pub at_zero_s: f64,
}

impl Phases {
    pub fn total_s(&self) -> f64 {
        self.filling_s + self.holding_s + self.exhausting_s + self.at_zero_s
    }

    fn per(&self, n: u64) -> Phases {
        let k = 1.0 / n.max(1) as f64;
        Phases {
            filling_s: self.filling_s * k,
            holding_s: self.holding_s * k,
            exhausting_s: self.exhausting_s * k,
            at_zero_s: self.at_zero_s * k,
        }
    }

    fn add(&mut self, o: &Phases) {
        self.filling_s += o.filling_s;
        self.holding_s += o.holding_s;
        self.exhausting_s += o.exhausting_s;
        self.at_zero_s += o.at_zero_s;
    }
}

/// Splits a truth timeline `(sim_time_s, fills_ms)` (any order) into phases;
/// a gap of 5 s or more (a restarted simulator) is skipped.
pub fn phases(timeline: &[(f64, Vec<f64>)]) -> Phases {
    let mut t: Vec<&(f64, Vec<f64>)> = timeline.iter().collect();
    t.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut p = Phases::default();
    for w in t.windows(2) {
        let ((t0, a), (t1, b)) = (w[0], w[1]);
        let dt = t1 - t0;
        if !(dt > 0.0 && dt < 5.0) || a.len() != b.len() {
            continue;
        }
        let rising = a.iter().zip(b).any(|(x, y)| y > &(x + FILL_EPS_MS));
        let falling = a.iter().zip(b).any(|(x, y)| y < &(x - FILL_EPS_MS));
        let empty = a.iter().chain(b).all(|f| *f < paul_common::msg::EMPTY_MS);
        let slot = if rising {
            &mut p.filling_s
        } else if falling {
            &mut p.exhausting_s
        } else if empty {
            &mut p.at_zero_s
        } else {
            &mut p.holding_s
        };
        *slot += dt;
    }
    p
}

/// The spread of repeated measurements of one vector: the RMS distance of
/// the positions from their mean, mm (NaN with fewer than two).
pub fn spread_mm(positions: &[Vec3]) -> f64 {
    if positions.len() < 2 {
        return f64::NAN;
    }
    let n = positions.len() as f64;
    let mut mean = [0.0; 3];
    for p in positions {
        for k in 0..3 {
            mean[k] += p[k] / n;
        }
    }
    let ss: f64 = positions
        .iter()
        .map(|p| distance_mm(*p, mean).powi(2))
        .sum();
    (ss / n).sqrt()
}

/// How many samples a run had handled by rig time `limit_s`, from its
/// `(handled, rig_s)` curve.
pub fn handled_by(curve: &[(u64, f64)], limit_s: f64) -> u64 {
    curve
        .iter()
        .filter(|(_, s)| *s <= limit_s + 1e-9)
        .map(|(n, _)| *n)
        .max()
        .unwrap_or(0)
}

/// One campaign as the experiment saw it.
#[derive(Debug, Clone, Serialize)]
struct Run {
    name: String,
    protocol: &'static str,
    seed: u64,
    state: CampaignState,
    recorded: u64,
    discarded: u64,
    rig_s: f64,
    wall_s: f64,
    /// `(samples handled, rig s)` after each sample.
    curve: Vec<(u64, f64)>,
    phases: Option<Phases>,
    #[serde(skip)]
    samples: Vec<DatasetSample>,
}

impl Run {
    fn handled(&self) -> u64 {
        self.recorded + self.discarded
    }
}

/// The truth timeline collected while a campaign runs.
type Timeline = Arc<Mutex<Vec<(f64, Vec<f64>)>>>;

/// Runs campaigns through the recorder.
struct Campaigns {
    session: zenoh::Session,
    keys: Keys,
    dir: PathBuf,
    t_max_ms: f64,
    pose_source: PoseSource,
    timeline: Timeline,
    with_truth: bool,
    _truth: zenoh::pubsub::Subscriber<()>,
}

impl Campaigns {
    /// One campaign; with `stop_at_rig_s` it is stopped once its rig time
    /// passes that.
    async fn run(
        &self,
        name: &str,
        protocol: Protocol,
        seed: u64,
        samples: u64,
        stop_at_rig_s: Option<f64>,
        bar: &indicatif::ProgressBar,
    ) -> Result<Run, ExperimentError> {
        let out = self.dir.join(format!("{name}.mcap"));
        if out.exists() {
            std::fs::remove_file(&out)
                .during_with(|| format!("removing the last run's {}", out.display()))?;
        }
        let protocol_name = PROTOCOLS
            .iter()
            .find(|p| p.0 == protocol)
            .map(|p| p.1)
            .unwrap_or("ours");
        bar.set_message(format!("protocols: {name}"));
        let progress = self
            .session
            .declare_subscriber(self.keys.recorder_progress())
            .await
            .during("subscribing to the campaign progress")?;
        self.lock().clear();
        let request = CampaignRequest {
            samples,
            t_max_ms: self.t_max_ms,
            seed,
            strategy: CampaignStrategy::Uniform,
            out: out.clone(),
            payload_g: None,
            protocol,
            pose_source: self.pose_source,
            dataset: Some(name.to_string()),
            settle: None,
            wait_s: None,
        };
        let key = self.keys.recorder_campaign();
        let start = CampaignControl::Start { request };
        let status: CampaignStatus = query(&self.session, &key, &start, SILENT)
            .await
            .during_with(|| format!("starting campaign {name} on the recorder ({key})"))?;
        let mut last = status.campaign.ok_or_else(|| {
            ExperimentError::Rig(format!("the recorder started no campaign for {name}"))
        })?;
        let mut curve = vec![(0, 0.0)];
        let mut stop_sent = false;
        let mut shown = 0;
        while !finished(&last) {
            let got = tokio::time::timeout(SILENT, progress.recv_async()).await;
            let s = match got {
                Ok(Ok(s)) => s,
                Ok(Err(_)) => {
                    return Err(ExperimentError::Rig(format!(
                        "the progress subscription closed during {name}"
                    )))
                }
                Err(_) => {
                    return Err(ExperimentError::Rig(format!(
                        "no progress from the recorder for {} s during campaign {name}",
                        SILENT.as_secs()
                    )))
                }
            };
            let Ok(p) = serde_json::from_slice::<CampaignProgress>(&s.payload().to_bytes()) else {
                continue;
            };
            if p.id != name {
                continue;
            }
            let handled = p.recorded + p.failures;
            if handled > curve.last().map_or(0, |c| c.0) {
                curve.push((handled, p.rig_s));
                bar.inc(handled - shown);
                shown = handled;
            }
            if let (Some(limit), false) = (stop_at_rig_s, stop_sent) {
                if p.rig_s >= limit && !finished(&p) {
                    stop_sent = true;
                    let stop = CampaignControl::Stop;
                    let _: CampaignStatus = query(&self.session, &key, &stop, SILENT)
                        .await
                        .during_with(|| format!("stopping campaign {name}"))?;
                }
            }
            last = p;
        }
        if last.state == CampaignState::Failed {
            return Err(ExperimentError::Rig(format!(
                "campaign {name} failed: {}",
                last.error.clone().unwrap_or_default()
            )));
        }
        let phases = self.with_truth.then(|| phases(&self.lock()));
        let samples = read_dataset(&out)
            .during_with(|| format!("reading campaign {name}'s file"))?
            .samples;
        Ok(Run {
            name: name.to_string(),
            protocol: protocol_name,
            seed,
            state: last.state,
            recorded: last.recorded,
            discarded: last.failures,
            rig_s: last.rig_s,
            wall_s: last.wall_s,
            curve,
            phases,
            samples,
        })
    }

    /// The repeatability campaigns: `--repeats` of each protocol over the
    /// same `--repeat-vectors` vectors, alternating; per protocol, in order.
    async fn repeat(
        &self,
        a: &Args,
        seed: u64,
        label: &str,
        bar: &indicatif::ProgressBar,
    ) -> Result<Vec<Vec<Run>>, ExperimentError> {
        let mut repeats: Vec<Vec<Run>> = vec![Vec::new(), Vec::new()];
        for r in 0..a.repeats {
            for (k, (protocol, name)) in PROTOCOLS.iter().enumerate() {
                let name = format!("{name}-{label}-{}", r + 1);
                let run = self
                    .run(&name, *protocol, seed, a.repeat_vectors, None, bar)
                    .await?;
                repeats[k].push(run);
            }
        }
        Ok(repeats)
    }

    /// [`Campaigns::repeat`] with the simulated rig's flow noise off, put
    /// back as it was afterwards (also when a campaign failed).
    async fn repeat_quietly(
        &self,
        a: &Args,
        seed: u64,
        bar: &indicatif::ProgressBar,
    ) -> Result<Vec<Vec<Run>>, ExperimentError> {
        let key = self.keys.sim_control();
        let noise = |relative| SimControl::FlowNoise { relative };
        let was: SimFaults = query(&self.session, &key, &SimControl::Faults, SILENT)
            .await
            .during_with(|| format!("asking the simulated rig its flow noise ({key})"))?;
        let _: SimFaults = query(&self.session, &key, &noise(0.0), SILENT)
            .await
            .during_with(|| format!("switching the simulated rig's flow noise off ({key})"))?;
        let runs = self.repeat(a, seed, "quiet", bar).await;
        let back: Result<SimFaults, ExperimentError> =
            query(&self.session, &key, &noise(was.flow_noise), SILENT)
                .await
                .during_with(|| {
                    format!(
                        "putting the simulated rig's flow noise back to {} ({key})",
                        was.flow_noise
                    )
                });
        let runs = runs?;
        back?;
        Ok(runs)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<(f64, Vec<f64>)>> {
        self.timeline.lock().unwrap_or_else(|e| e.into_inner())
    }
}

fn finished(p: &CampaignProgress) -> bool {
    matches!(
        p.state,
        CampaignState::Done | CampaignState::Failed | CampaignState::Stopped
    )
}

/// One protocol's figures.
#[derive(Debug, Clone, Serialize)]
struct Figures {
    protocol: &'static str,
    /// The timed run: samples recorded, discarded, its rig time.
    timed_recorded: u64,
    timed_discarded: u64,
    timed_rig_s: f64,
    rig_s_per_sample: f64,
    samples_per_rig_hour: f64,
    /// Per vector of the repeatability test, mm.
    spreads_mm: Vec<f64>,
    spread_mean_mm: f64,
    /// The standard error of that mean, mm.
    spread_se_mm: f64,
    spread_max_mm: f64,
    /// The same with the simulated rig's flow noise off: what the protocol
    /// itself adds (absent on a real rig).
    quiet_spreads_mm: Option<Vec<f64>>,
    quiet_spread_mean_mm: Option<f64>,
    /// Samples the forward model was built from (those within the equal rig time).
    fk_samples: u64,
    fk_errors_mm: Vec<f64>,
    fk_mean_mm: f64,
    fk_median_mm: f64,
    /// Rig time per handled sample by phase, over every campaign of this protocol.
    phases_per_sample: Option<Phases>,
}

/// Each vector's spread over the repetitions `runs` of one protocol, mm.
fn spreads_of(runs: &[Run], vectors: u64) -> Vec<f64> {
    (0..vectors)
        .map(|i| {
            let ps: Vec<Vec3> = runs
                .iter()
                .filter_map(|r| r.samples.iter().find(|s| s.index == i))
                .map(|s| s.position_mm)
                .collect();
            spread_mm(&ps)
        })
        .collect()
}

/// The paper forward model of `train` scored on `test`: position errors, mm.
fn fk_errors(train: &[DatasetSample], test: &[DatasetSample]) -> Result<Vec<f64>, ExperimentError> {
    let table = Table::from_samples(None, train).during("building the forward table")?;
    Ok(test
        .iter()
        .filter_map(|s| {
            let (pose, _) = paul_kinematics::paper::fk(&table, &times_of(s)?)?;
            Some(distance_mm(pose.position_mm, s.position_mm))
        })
        .collect())
}

/// Runs the experiment; returns the console summary.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    ensure_options(
        a.samples >= 1 && a.repeat_vectors >= 1 && a.repeats >= 2 && a.held_out >= 1,
        || {
            "--samples, --repeat-vectors and --held-out must be at least 1, --repeats at least 2"
                .into()
        },
    )?;
    let cfg = ctx.cfg;
    let how = format!(
        "experiment protocols runs campaigns on the rig in {}",
        cfg.path.display()
    );
    let session = join_rig(ctx.service, cfg).await.during(how.clone())?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    for service in ["recorder", "valves"] {
        paul_common::alive::require_alive(&session, &keys, service)
            .await
            .during(how.clone())?;
    }
    let pose_source = ctx.steer.pose_source;
    if pose_source == PoseSource::Beacon {
        paul_common::alive::require_alive(&session, &keys, "triangulator")
            .await
            .during(how.clone())?;
    }
    let with_truth = paul_common::alive::require_alive(&session, &keys, "sim")
        .await
        .is_ok();
    ensure_options(with_truth || pose_source == PoseSource::Beacon, || {
        format!("{how}: the poses come from the simulated truth (--pose-source truth), which only the simulated rig (paul-sim) publishes")
    })?;
    let timeline: Timeline = Arc::default();
    let sink = timeline.clone();
    let truth = session
        .declare_subscriber(keys.sim_truth())
        .callback(move |s| {
            if let Ok(t) = serde_json::from_slice::<SimTruth>(&s.payload().to_bytes()) {
                sink.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push((t.sim_time_s, t.fills_ms));
            }
        })
        .await
        .during("subscribing to the simulated truth")?;
    let dir = absolute(&ctx.report.dir().join("campaigns"));
    std::fs::create_dir_all(&dir).during_with(|| format!("creating {}", dir.display()))?;
    let campaigns = Campaigns {
        session: session.clone(),
        keys,
        dir,
        t_max_ms: cfg.rig.rig.t_max_ms,
        pose_source,
        timeline,
        with_truth,
        _truth: truth,
    };
    if pose_source == PoseSource::Beacon {
        // The cameras see the beacon only when its LEDs are lit.
        let led = paul_common::msg::ValveCommand::Led { rgb: [255; 3] };
        let _: paul_common::msg::ValveReply =
            query(&session, &campaigns.keys.valves_command(), &led, SILENT)
                .await
                .during("lighting the beacon's LEDs")?;
    }

    let rep_seed = a.seed + 1000;
    let held_seed = a.seed + 2000;
    // ours may record up to this many times the paper's samples in the same rig time
    let ours_cap = a.samples * 4 + 4;
    let repeat_runs = if with_truth { 2 } else { 1 };
    let total = a.samples + ours_cap + repeat_runs * 2 * a.repeats * a.repeat_vectors + a.held_out;
    let bar = progress(total, "protocols");
    let paper_timed = campaigns
        .run(
            "paper-timed",
            Protocol::Paper,
            a.seed,
            a.samples,
            None,
            &bar,
        )
        .await?;
    let ours_timed = campaigns
        .run(
            "ours-timed",
            Protocol::Ours,
            a.seed,
            ours_cap,
            Some(paper_timed.rig_s),
            &bar,
        )
        .await?;
    bar.inc(ours_cap.saturating_sub(ours_timed.handled()));
    let repeats = campaigns.repeat(a, rep_seed, "repeat", &bar).await?;
    let quiet = if with_truth {
        Some(campaigns.repeat_quietly(a, rep_seed, &bar).await?)
    } else {
        None
    };
    let held = campaigns
        .run(
            "held-out",
            Protocol::Ours,
            held_seed,
            a.held_out,
            None,
            &bar,
        )
        .await?;
    bar.finish_and_clear();
    let _ = session.close().await;

    let timed = [&ours_timed, &paper_timed];
    let mut figures = Vec::new();
    for (k, (_, name)) in PROTOCOLS.iter().enumerate() {
        let t = timed[k];
        let spreads = spreads_of(&repeats[k], a.repeat_vectors);
        let quiet_spreads = quiet.as_ref().map(|q| spreads_of(&q[k], a.repeat_vectors));
        // the samples measured within the paper's timed rig time
        let within = handled_by(&t.curve, paper_timed.rig_s);
        let train: Vec<DatasetSample> = t
            .samples
            .iter()
            .filter(|s| s.index < within)
            .cloned()
            .collect();
        let errors = fk_errors(&train, &held.samples)?;
        let s = stats(&errors);
        let sp = stats(&spreads);
        let phases_per_sample = with_truth.then(|| {
            let mut sum = Phases::default();
            let mut n = 0;
            for r in std::iter::once(t).chain(repeats[k].iter()) {
                if let Some(p) = &r.phases {
                    sum.add(p);
                    n += r.handled();
                }
            }
            sum.per(n)
        });
        figures.push(Figures {
            protocol: name,
            timed_recorded: t.recorded,
            timed_discarded: t.discarded,
            timed_rig_s: t.rig_s,
            rig_s_per_sample: t.rig_s / t.handled().max(1) as f64,
            samples_per_rig_hour: t.recorded as f64 / (t.rig_s / 3600.0).max(1e-9),
            spread_se_mm: sp.std / (spreads.len().max(1) as f64).sqrt(),
            spreads_mm: spreads,
            spread_mean_mm: sp.mean,
            spread_max_mm: sp.max,
            quiet_spread_mean_mm: quiet_spreads.as_ref().map(|s| stats(s).mean),
            quiet_spreads_mm: quiet_spreads,
            fk_samples: train.len() as u64,
            fk_errors_mm: errors,
            fk_mean_mm: s.mean,
            fk_median_mm: s.median,
            phases_per_sample,
        });
    }
    // ours with as many samples as the paper protocol recorded: accuracy per sample
    let same_count: Vec<DatasetSample> = ours_timed
        .samples
        .iter()
        .take(paper_timed.recorded as usize)
        .cloned()
        .collect();
    let same_count_errors = fk_errors(&same_count, &held.samples)?;
    let mut runs: Vec<&Run> = vec![&paper_timed, &ours_timed];
    runs.extend(repeats.iter().flatten());
    runs.extend(quiet.iter().flatten().flatten());
    runs.push(&held);
    write_report(a, ctx, &figures, &same_count_errors, &runs, &held)
}

/// Whether ours repeats no worse than the paper protocol as the rig is (its
/// flow noise on): a lower mean spread, or a higher one by less than twice
/// the standard error of the difference (the two cannot be told apart).
fn repeatability_verdict(ours: &Figures, paper: &Figures) -> String {
    let diff = ours.spread_mean_mm - paper.spread_mean_mm;
    let two_se = 2.0 * ours.spread_se_mm.hypot(paper.spread_se_mm);
    if diff <= 0.0 {
        "no worse (met)".into()
    } else if diff <= two_se {
        format!(
            "no worse (met: {} mm more, within the ±{} mm, 2 standard errors, that these \
             measurements resolve)",
            f2(diff),
            f2(two_se)
        )
    } else {
        format!(
            "no worse (not met: {} mm more, past 2 standard errors, ±{} mm)",
            f2(diff),
            f2(two_se)
        )
    }
}

/// `p` made absolute against the current folder (the recorder resolves
/// relative paths against its own folder).
fn absolute(p: &Path) -> PathBuf {
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(p))
            .unwrap_or_else(|_| p.to_path_buf())
    }
}

#[derive(Serialize)]
struct Results<'a> {
    time_scale: f64,
    pose_source: &'a str,
    seed: u64,
    figures: &'a [Figures],
    ours_same_count_fk_mean_mm: f64,
    runs: &'a [&'a Run],
}

fn f2(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".into()
    }
}

/// Rows `[i, a[i], b[i]]`, NaN where one is shorter.
fn side_by_side(a: &[f64], b: &[f64]) -> Vec<Vec<f64>> {
    side_by_side_all(&[a.to_vec(), b.to_vec()])
}

/// Rows of `[index, columns[0][i], columns[1][i], …]`, NaN where a column is short.
fn side_by_side_all(columns: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let rows = columns.iter().map(Vec::len).max().unwrap_or(0);
    (0..rows)
        .map(|i| {
            std::iter::once(i as f64)
                .chain(
                    columns
                        .iter()
                        .map(|c| c.get(i).copied().unwrap_or(f64::NAN)),
                )
                .collect()
        })
        .collect()
}

fn write_report(
    a: &Args,
    ctx: &Context<'_>,
    figures: &[Figures],
    same_count_errors: &[f64],
    runs: &[&Run],
    held: &Run,
) -> Result<String, ExperimentError> {
    let (ours, paper) = (&figures[0], &figures[1]);
    let scale = ctx.cfg.rig.rig.time_scale;
    let same = stats(same_count_errors);
    ctx.report.json(
        "protocols.json",
        &Results {
            time_scale: scale,
            pose_source: pose_source_text(ctx),
            seed: a.seed,
            figures,
            ours_same_count_fk_mean_mm: same.mean,
            runs,
        },
    )?;
    let header = [
        "protocol",
        "rig_s_per_sample",
        "samples_per_rig_hour",
        "spread_mean_mm",
        "spread_max_mm",
        "fk_samples",
        "fk_mean_mm",
        "fk_median_mm",
        "filling_s",
        "holding_s",
        "exhausting_s",
        "at_zero_s",
    ];
    let rows: Vec<Vec<String>> = figures
        .iter()
        .map(|f| {
            let p = f.phases_per_sample.unwrap_or(Phases {
                filling_s: f64::NAN,
                holding_s: f64::NAN,
                exhausting_s: f64::NAN,
                at_zero_s: f64::NAN,
            });
            let mut r = vec![f.protocol.to_string()];
            r.extend(
                [
                    f.rig_s_per_sample,
                    f.samples_per_rig_hour,
                    f.spread_mean_mm,
                    f.spread_max_mm,
                    f.fk_samples as f64,
                    f.fk_mean_mm,
                    f.fk_median_mm,
                    p.filling_s,
                    p.holding_s,
                    p.exhausting_s,
                    p.at_zero_s,
                ]
                .map(|v| format!("{v}")),
            );
            r
        })
        .collect();
    ctx.report.csv_text("protocols.csv", &header, &rows)?;
    let mut columns = vec![ours.spreads_mm.clone(), paper.spreads_mm.clone()];
    let mut names = vec!["vector", "ours_spread_mm", "paper_spread_mm"];
    if let (Some(o), Some(p)) = (&ours.quiet_spreads_mm, &paper.quiet_spreads_mm) {
        columns.extend([o.clone(), p.clone()]);
        names.extend(["ours_quiet_spread_mm", "paper_quiet_spread_mm"]);
    }
    ctx.report
        .csv("repeatability.csv", &names, &side_by_side_all(&columns))?;
    ctx.report.csv(
        "fk-errors.csv",
        &["held_out", "ours_error_mm", "paper_error_mm"],
        &side_by_side(&ours.fk_errors_mm, &paper.fk_errors_mm),
    )?;
    let curve = |f: &Figures| -> Series {
        let run = runs
            .iter()
            .find(|r| r.name == format!("{}-timed", f.protocol));
        Series::new(
            format!("{} protocol", f.protocol),
            run.map(|r| r.curve.iter().map(|(n, s)| (s / 60.0, *n as f64)).collect())
                .unwrap_or_default(),
        )
    };
    ctx.report.lines(
        "samples-over-rig-time.png",
        "Samples measured against rig time",
        "rig time (min)",
        "samples handled",
        &[curve(ours), curve(paper)],
    )?;

    let ratio = ours.samples_per_rig_hour / paper.samples_per_rig_hour;
    let together = ctx.cfg.rig.safety.fill_together;
    let filling = if together {
        "the rig file lets a set's bladders fill together (`safety.fill_together`), \
         as the paper's bench opened its valves together, for both protocols alike"
    } else {
        "the rig file has one inflation at a time (`safety.fill_together` off), for \
         both protocols alike"
    };
    let verdict = |ok: bool| if ok { "met" } else { "not met" };
    let settle = paul_rig::settle::default_params();
    let window_s = settle.window_ms / 1000.0;
    let quiet_row = match (ours.quiet_spread_mean_mm, paper.quiet_spread_mean_mm) {
        (Some(o), Some(p)) => vec![
            "the same with the simulated rig's flow noise off: what the protocol itself adds (mean, mm)"
                .into(),
            f2(o),
            f2(p),
            format!("no worse ({})", verdict(o <= p)),
        ],
        _ => vec![
            "the same with the flow noise off (simulated rig only)".into(),
            "-".into(),
            "-".into(),
            String::new(),
        ],
    };
    let mut md = Markdown::new();
    md.heading(1, "Campaign protocols: ours against the paper's (protocols)")
        .paragraph(&format!(
            "Both protocols run by the recorder on the same rig in one run: `--protocol ours` \
             (set the times, settle from the pose stream, vent until the gateway's estimates \
             are empty, then the next sample at once) and `--protocol paper` (the paper's host code rebuilt: \
             set, a fixed 1000 ms pause, a snapshot with up to 10 tries, exhaust everything \
             for 3000 ms, a 3000 ms pause at rest). Poses from {}; the rig's time scale is \
             {scale} (rig seconds per wall second: every rig time here is the simulated \
             clock's); {filling}. Seeds: timed runs {}, repeatability {}, held-out {}. \
             Command: `paulctl experiment protocols --samples {} --repeat-vectors {} --repeats {} \
             --held-out {} --seed {}`.",
            pose_source_text(ctx),
            a.seed,
            a.seed + 1000,
            a.seed + 2000,
            a.samples,
            a.repeat_vectors,
            a.repeats,
            a.held_out,
            a.seed
        ))
        .heading(2, "Results")
        .table(
            &["", "ours", "paper protocol", "target"],
            &[
                vec![
                    "rig time per sample (s)".into(),
                    f2(ours.rig_s_per_sample),
                    f2(paper.rig_s_per_sample),
                    String::new(),
                ],
                vec![
                    "samples per rig-hour".into(),
                    format!("{:.0}", ours.samples_per_rig_hour),
                    format!("{:.0}", paper.samples_per_rig_hour),
                    format!("≥ 2× ({ratio:.2}×: {})", verdict(ratio >= 2.0)),
                ],
                vec![
                    format!(
                        "repeatability: spread of {} vectors × {} (mean ± its standard error / max, mm)",
                        a.repeat_vectors, a.repeats
                    ),
                    format!(
                        "{} ± {} / {}",
                        f2(ours.spread_mean_mm),
                        f2(ours.spread_se_mm),
                        f2(ours.spread_max_mm)
                    ),
                    format!(
                        "{} ± {} / {}",
                        f2(paper.spread_mean_mm),
                        f2(paper.spread_se_mm),
                        f2(paper.spread_max_mm)
                    ),
                    repeatability_verdict(ours, paper),
                ],
                quiet_row,
                vec![
                    format!(
                        "paper-method FK error on {} held-out samples after {:.0} rig s (mean / median, mm)",
                        held.samples.len(),
                        paper.timed_rig_s
                    ),
                    format!("{} / {}", f2(ours.fk_mean_mm), f2(ours.fk_median_mm)),
                    format!("{} / {}", f2(paper.fk_mean_mm), f2(paper.fk_median_mm)),
                    format!("lower ({})", verdict(ours.fk_mean_mm < paper.fk_mean_mm)),
                ],
                vec![
                    "samples in that rig time (recorded, of them discarded)".into(),
                    format!("{} ({})", ours.fk_samples, ours.timed_discarded),
                    format!("{} ({})", paper.fk_samples, paper.timed_discarded),
                    String::new(),
                ],
            ],
        )
        .paragraph(&format!(
            "The paper itself reports 6.76 s per point (std 0.63 s) over its seven datasets on \
             the real rig. The spread of a vector is the RMS distance of its {} positions from \
             their mean; the repetitions are separate campaigns of the same vectors in the same \
             order. With the rig as it is, both spreads are mostly its flow noise (each valve \
             opening's flow varies, whatever the protocol), so the simulated rig measures them \
             again with that noise switched off (`{{\"op\":\"flow_noise\",\"relative\":0}}` on \
             `<ns>/sim/control`): what is left is the protocol's own, from where in the swing \
             its pose is taken. The held-out samples are measured by our protocol (each pose settled: the \
             arm still at those times), the same for both models. With as many samples as the paper protocol recorded ({}), \
             ours gives a mean FK error of {} mm: the rest of the difference is the extra \
             samples the saved rig time bought.",
            a.repeats,
            paper.timed_recorded,
            f2(same.mean)
        ))
        .image("samples over rig time", "samples-over-rig-time.png");
    if let (Some(po), Some(pp)) = (ours.phases_per_sample, paper.phases_per_sample) {
        let row = |what: &str, o: f64, p: f64, bought: &str| {
            vec![
                what.to_string(),
                f2(o),
                f2(p),
                f2(p - o),
                bought.to_string(),
            ]
        };
        md.heading(2, "What each part bought")
            .paragraph(
                "Rig time per sample, split by what the simulated truth's bladder fills were \
                 doing (every campaign of the protocol: the timed run and the repetitions, the \
                 start of each campaign included; the split is as fine as the truth stream, \
                 one message per few rig ms at this time scale).",
            )
            .table(
                &[
                    "phase",
                    "ours (s)",
                    "paper (s)",
                    "saved (s)",
                    "what does it",
                ],
                &[
                    row(
                        "filling (a fill rising)",
                        po.filling_s,
                        pp.filling_s,
                        if together {
                            "nothing: the same times, the bladders filling together under \
                             the rig file for both; this is the floor of both"
                        } else {
                            "nothing: the same times under the bench's rule of one inflation \
                             at a time, so bladders cannot fill together; this is the floor of \
                             both"
                        },
                    ),
                    row(
                        "holding (air held: settle or capture pause)",
                        po.holding_s,
                        pp.holding_s,
                        &format!(
                            "event-driven settling: the pose is the mean of a {:.0} ms window \
                             (a whole swing) whose every pose lies within {} mm of it, not a \
                             snapshot after the fixed 1000 ms pause{}",
                            settle.window_ms,
                            settle.threshold_mm,
                            if po.holding_s > pp.holding_s {
                                "; on this rig that takes longer than the pause (the window \
                                 itself, and the swing after the last fill), the price of a \
                                 pose known to be settled whatever the arm carries"
                            } else {
                                ""
                            }
                        ),
                    ),
                    row(
                        "exhausting (a fill falling)",
                        po.exhausting_s,
                        pp.exhausting_s,
                        "both exhaust every bladder at once; the same air leaves as fast",
                    ),
                    row(
                        "at zero (every bladder empty)",
                        po.at_zero_s,
                        pp.at_zero_s,
                        &format!(
                            "stopping the exhaust when the gateway's estimates are empty (the \
                             gateway says so at once), and starting the next sample while the \
                             arm still swings at rest (the swing dies out during the next fill, \
                             and that pose is settled from the stream), instead of the rest of \
                             the 3000 ms exhaust and the 3000 ms pause{}",
                            if together {
                                "; most of what is left is the estimates' margin: they count \
                                 every open ms as full flow while bladders filling together \
                                 get less, so they empty after the bladders do"
                            } else {
                                ""
                            }
                        ),
                    ),
                    row("total", po.total_s(), pp.total_s(), ""),
                ],
            )
            .paragraph(&format!(
                "The bound for any protocol that fills as the bench allows ({}): the \
                 filling ({} s per sample) is the same for both, so 2× leaves \
                 ours {} s per sample for everything else; its exhausting alone takes {} s, so \
                 with nothing at all at zero and a settle of exactly one {:.0} ms window ours \
                 would reach {}× at most; it spends {} s more holding than that window and {} s \
                 at zero. Not measured as variants (the recorder has no option for them): \
                 reordering the vectors cannot shorten a fill from zero{}.",
                if together {
                    "bladders together"
                } else {
                    "one bladder at a time"
                },
                f2(po.filling_s),
                f2(pp.total_s() / 2.0 - po.filling_s),
                f2(po.exhausting_s),
                settle.window_ms,
                f2(pp.total_s() / (po.filling_s + window_s + po.exhausting_s)),
                f2(po.holding_s - window_s),
                f2(po.at_zero_s),
                if together {
                    ""
                } else {
                    "; filling bladders together needs the rig file's \
                     `safety.fill_together`"
                },
            ));
    }
    let lines: Vec<Vec<String>> = runs
        .iter()
        .map(|r| {
            vec![
                r.name.clone(),
                r.protocol.to_string(),
                r.seed.to_string(),
                format!("{:?}", r.state).to_lowercase(),
                r.recorded.to_string(),
                r.discarded.to_string(),
                format!("{:.1}", r.rig_s),
                format!("{:.1}", r.wall_s),
            ]
        })
        .collect();
    md.heading(2, "Campaigns")
        .table(
            &[
                "campaign",
                "protocol",
                "seed",
                "state",
                "recorded",
                "discarded",
                "rig s",
                "wall s",
            ],
            &lines,
        )
        .paragraph(
            "Raw numbers: `protocols.csv` (the table), `repeatability.csv` (each vector's \
             spread), `fk-errors.csv` (each held-out sample's error), `protocols.json` \
             (everything, with each campaign's samples-against-rig-time curve); the campaign \
             files are in `campaigns/` (not kept in the committed example).",
        );
    ctx.report.markdown(&md)?;
    Ok(format!(
        "protocols: ours {:.2} s per sample ({:.0}/rig-h), paper {:.2} s ({:.0}/rig-h), {ratio:.2}×; \
         spread ours {} mm, paper {} mm; FK after {:.0} rig s: ours {} mm ({} samples), paper {} mm ({} samples)\n",
        ours.rig_s_per_sample,
        ours.samples_per_rig_hour,
        paper.rig_s_per_sample,
        paper.samples_per_rig_hour,
        f2(ours.spread_mean_mm),
        f2(paper.spread_mean_mm),
        paper.timed_rig_s,
        f2(ours.fk_mean_mm),
        ours.fk_samples,
        f2(paper.fk_mean_mm),
        paper.fk_samples
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_follow_the_fills() {
        let t = |s: f64, f: f64| (s, vec![f, 0.0]);
        // fill 0 -> 100, hold, exhaust, rest
        let timeline = vec![
            t(0.0, 0.0),
            t(0.1, 50.0),
            t(0.2, 100.0),
            t(0.5, 100.0),
            t(0.7, 10.0),
            t(0.8, 0.0),
            t(1.8, 0.0),
        ];
        let p = phases(&timeline);
        assert!((p.filling_s - 0.2).abs() < 1e-9, "{p:?}");
        assert!((p.holding_s - 0.3).abs() < 1e-9, "{p:?}");
        assert!((p.exhausting_s - 0.3).abs() < 1e-9, "{p:?}");
        assert!((p.at_zero_s - 1.0).abs() < 1e-9, "{p:?}");
        assert!((p.total_s() - 1.8).abs() < 1e-9);
        // a gap of more than 5 s (a restarted simulator) is skipped
        let gap = vec![t(0.0, 0.0), t(0.1, 0.0), t(10.0, 0.0), t(10.1, 0.0)];
        assert!((phases(&gap).total_s() - 0.2).abs() < 1e-9);
    }

    #[test]
    fn spread_is_the_rms_distance_from_the_mean() {
        let s = spread_mm(&[[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]);
        assert!((s - 1.0).abs() < 1e-12);
        assert!(spread_mm(&[[0.0; 3]]).is_nan());
    }

    #[test]
    fn handled_by_reads_the_curve() {
        let c = [(0, 0.0), (1, 4.0), (2, 8.5), (3, 12.0)];
        assert_eq!(handled_by(&c, 10.0), 2);
        assert_eq!(handled_by(&c, 12.0), 3);
        assert_eq!(handled_by(&c, 1.0), 0);
    }
}
