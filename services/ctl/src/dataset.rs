//! `paulctl dataset`: make a generated dataset straight from the simulated
//! physics (no cameras, no serial: for big solver tables and benchmarks), and
//! look at a dataset MCAP file.

use std::path::{Path, PathBuf};

use anyhow::Context as _;
use paul_common::dataset::{read_datasets, DatasetInfo, DatasetWriter, WriterOptions};
use paul_common::msg::SampleSource;
use paul_common::{Keys, LoadedConfig};
use paul_twin::generator::{Generator, GeneratorConfig};
use paul_twin::physics::Arm;

/// What to do with datasets.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum DatasetCmd {
    /// Generate a dataset from the simulated arm's physics under the paper's
    /// sampling rules (random times below t_max, at most two bladders per
    /// segment, back to zero between samples). Marked `generated`, never as
    /// camera-measured.
    Generate(GenerateArgs),
    /// Summarise one or more dataset MCAP files (samples, source, extents).
    /// Join dataset sessions into one file, keeping each sample's dataset id.
    Merge(crate::export::MergeArgs),
    /// Write samples as CSV (pandas, a spreadsheet).
    Export(crate::export::ExportArgs),
    Info {
        /// Dataset MCAP files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

/// Options of `paulctl dataset generate`.
#[derive(Debug, Clone, clap::Args)]
pub struct GenerateArgs {
    /// Output MCAP file.
    #[arg(short, long)]
    pub out: PathBuf,
    /// Number of samples (the paper's dataset: 1200).
    #[arg(short = 'n', long, default_value_t = 1200)]
    pub samples: u64,
    /// Longest inflation time, ms (default: the rig file's `rig.t_max_ms`).
    #[arg(long)]
    pub t_max_ms: Option<f64>,
    /// Measurement noise added to each sphere coordinate, mm (standard deviation).
    #[arg(long, default_value_t = 0.3)]
    pub noise_mm: f64,
    /// Tip payload, grams (default: the rig file's `sim.payload_g`).
    #[arg(long)]
    pub payload_g: Option<f64>,
    /// Seed of the time vectors and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Dataset id (default: the output file's stem).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Simulate each swing and record how long it took to settle (slower).
    #[arg(long)]
    pub simulate_settling: bool,
}

/// Runs one `paulctl dataset` command.
pub fn run(cmd: DatasetCmd, cfg: &LoadedConfig) -> anyhow::Result<()> {
    match cmd {
        DatasetCmd::Generate(a) => generate(&a, cfg),
        DatasetCmd::Info { files, json } => info(&files, json),
        DatasetCmd::Merge(a) => crate::export::merge(
            &a,
            &Keys::new(cfg.rig.rig.namespace.clone()).dataset_sample(),
        ),
        DatasetCmd::Export(a) => crate::export::export(&a),
    }
}

fn generate(a: &GenerateArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let rig = &cfg.rig;
    let mut params = rig.sim.clone().unwrap_or_default();
    if let Some(g) = a.payload_g {
        params.payload_g = g;
    }
    params
        .validate(rig)
        .map_err(|e| anyhow::anyhow!("field `{}`: {}", e.field, e.expected))?;
    let t_max_ms = a.t_max_ms.unwrap_or(rig.rig.t_max_ms);
    anyhow::ensure!(
        t_max_ms.is_finite() && t_max_ms > 0.0 && t_max_ms <= rig.safety.budget_ms,
        "--t-max-ms: expected more than 0 and at most the budget ({} ms), got {t_max_ms}",
        rig.safety.budget_ms
    );
    anyhow::ensure!(
        a.noise_mm.is_finite() && (0.0..=50.0).contains(&a.noise_mm),
        "--noise-mm: expected 0 to 50 mm, got {}",
        a.noise_mm
    );
    let dataset = a.dataset.clone().unwrap_or_else(|| stem(&a.out));
    let arm = Arm::new(&params, rig.arm.segments)?;
    let gen = Generator::new(
        arm,
        GeneratorConfig {
            rig: rig.rig.id.clone(),
            dataset: dataset.clone(),
            t_max_ms,
            samples: Some(a.samples),
            inflated_per_segment: rig.safety.max_inflated_per_segment,
            noise_mm: a.noise_mm,
            seed: a.seed,
            simulate_settling: a.simulate_settling,
            fill_together: rig.safety.fill_together,
            pressure_bar: rig.rig.line_pressure_bar,
            temperature_c: 21.0,
        },
    );
    if let Some(dir) = a.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let info = DatasetInfo::new(&rig.rig.id, &dataset, SampleSource::Generated, t_max_ms);
    let topic = Keys::new(rig.rig.namespace.clone()).dataset_sample();
    // Generated samples can be made again from the seed: chunks of 100 keep
    // the file small, and a killed run loses at most the last chunk.
    let options = WriterOptions {
        flush_every: std::num::NonZeroU32::new(100).expect("non-zero"),
        ..WriterOptions::default()
    };
    let mut writer = DatasetWriter::create_with(&a.out, &topic, info, options)?;
    let bar = indicatif::ProgressBar::new(a.samples).with_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:40}] {pos}/{len} samples, {elapsed} (eta {eta})",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_message(format!("generating {}", a.out.display()));
    for sample in gen {
        writer.write(&sample)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = writer.finish()?;
    println!(
        "wrote {} generated samples to {} ({} bytes)",
        summary.messages,
        summary.path.display(),
        summary.bytes
    );
    Ok(())
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "generated".into())
}

/// `paulctl dataset info --json`: the datasets together, then each file.
#[derive(serde::Serialize)]
struct InfoJson {
    samples: usize,
    duplicates: u64,
    extent_mm: Vec<f64>,
    sessions: Vec<SessionJson>,
}

/// One file of `paulctl dataset info --json`.
#[derive(serde::Serialize)]
struct SessionJson {
    path: PathBuf,
    samples: u64,
    complete: bool,
    /// Why the file ends early, when it does.
    truncated: Option<String>,
    rig: Option<String>,
    dataset: Option<String>,
    source: Option<SampleSource>,
    t_max_ms: Option<f64>,
}

fn info(files: &[PathBuf], json: bool) -> anyhow::Result<()> {
    let union = read_datasets(files)?;
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for s in &union.samples {
        for i in 0..3 {
            lo[i] = lo[i].min(s.position_mm[i]);
            hi[i] = hi[i].max(s.position_mm[i]);
        }
    }
    let extent: Vec<f64> = (0..3).map(|i| (hi[i] - lo[i]).max(0.0)).collect();
    let v = InfoJson {
        samples: union.samples.len(),
        duplicates: union.duplicates,
        extent_mm: extent.clone(),
        sessions: union
            .sessions
            .iter()
            .map(|r| SessionJson {
                path: r.path.clone(),
                samples: r.samples,
                complete: r.is_complete(),
                truncated: r.truncated.clone(),
                rig: r.info.as_ref().map(|i| i.rig.clone()),
                dataset: r.info.as_ref().map(|i| i.dataset.clone()),
                source: r.info.as_ref().map(|i| i.source),
                t_max_ms: r.info.as_ref().map(|i| i.t_max_ms),
            })
            .collect(),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    for s in &union.sessions {
        let (rig, ds, src) = s
            .info
            .as_ref()
            .map(|i| (i.rig.as_str(), i.dataset.as_str(), i.source.to_string()))
            .unwrap_or(("?", "?", "?".into()));
        println!(
            "{}: {} samples, rig {rig}, dataset {ds}, source {src}{}",
            s.path.display(),
            s.samples,
            s.truncated
                .as_ref()
                .map(|t| format!(" (truncated: {t})"))
                .unwrap_or_default()
        );
    }
    println!(
        "{} samples in all ({} duplicates dropped); tip workspace {:.0} x {:.0} x {:.0} mm",
        union.samples.len(),
        union.duplicates,
        extent[0],
        extent[1],
        extent[2]
    );
    Ok(())
}
