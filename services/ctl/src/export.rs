//! `paulctl dataset merge` and `paulctl dataset export --csv`: join dataset
//! sessions into one file keeping each sample's dataset id, and write a CSV
//! that pandas and a spreadsheet open. A file that is not a dataset (not
//! MCAP, or no samples and no `paul.dataset` record) is an error naming it.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use paul_common::dataset::{
    read_dataset, DatasetInfo, RecordingWriter, WriterOptions, DATASET_METADATA,
};
use paul_common::msg::DatasetSample;

/// Options of `paulctl dataset merge`.
#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// Dataset files (sessions) to join.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output MCAP file (must not exist).
    #[arg(short, long)]
    pub out: PathBuf,
    /// Topic of the samples (default: `<ns>/dataset/sample`).
    #[arg(long)]
    pub topic: Option<String>,
}

/// Options of `paulctl dataset export`.
#[derive(Debug, Clone, clap::Args)]
pub struct ExportArgs {
    /// Dataset files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output CSV file (`-` for standard output).
    #[arg(long)]
    pub csv: PathBuf,
}

/// Every sample of `files`, each file checked to be a dataset; repeats of
/// one `(rig, dataset, index)` dropped. Returns the samples and how many repeats.
pub fn gather(files: &[PathBuf]) -> anyhow::Result<(Vec<DatasetSample>, Vec<DatasetInfo>, u64)> {
    let mut seen = std::collections::HashSet::new();
    let (mut samples, mut infos, mut dups) = (Vec::new(), Vec::new(), 0);
    for f in files {
        let d = read_dataset(f)?;
        if d.samples.is_empty() && d.report.info.is_none() {
            anyhow::bail!(
                "{}: not a PAUL dataset (no `paul.dataset` record and no dataset samples)",
                f.display()
            );
        }
        if let Some(t) = &d.report.truncated {
            eprintln!("paulctl: {}: {t} (recovered)", f.display());
        }
        infos.extend(d.report.info);
        for s in d.samples {
            if seen.insert((s.rig.clone(), s.dataset.clone(), s.index)) {
                samples.push(s);
            } else {
                dups += 1;
            }
        }
    }
    Ok((samples, infos, dups))
}

/// `paulctl dataset merge`.
pub fn merge(a: &MergeArgs, default_topic: &str) -> anyhow::Result<()> {
    let (samples, infos, dups) = gather(&a.files)?;
    let first = infos
        .first()
        .cloned()
        .with_context(|| format!("{}: no `paul.dataset` record", a.files[0].display()))?;
    if let Some(other) = infos.iter().find(|i| i.source != first.source) {
        anyhow::bail!(
            "cannot merge a {} dataset with a {} one ({}): a generated or truth dataset must never pass for a measured one",
            first.source,
            other.source,
            other.dataset
        );
    }
    let name = a
        .out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "merged".into());
    let mut info = DatasetInfo::new(&first.rig, &name, first.source, first.t_max_ms);
    if infos.iter().any(|i| i.t_max_ms != first.t_max_ms) {
        info.t_max_ms = infos.iter().map(|i| i.t_max_ms).fold(0.0, f64::max);
    }
    let mut w = RecordingWriter::create_new(&a.out, WriterOptions::default())?;
    w.write_metadata(DATASET_METADATA, info.to_metadata())?;
    let sessions: Vec<String> = infos.iter().map(|i| i.dataset.clone()).collect();
    let meta = [("sessions".to_owned(), sessions.join(","))]
        .into_iter()
        .collect();
    w.write_metadata("paul.merge", meta)?;
    let topic = a.topic.clone().unwrap_or_else(|| default_topic.to_owned());
    let ch = w.add_channel::<DatasetSample>(&topic)?;
    for s in &samples {
        w.write(ch, s)?;
    }
    let summary = w.finish()?;
    println!(
        "merged {} samples of {} sessions into {} ({} bytes, {dups} repeats dropped)",
        samples.len(),
        a.files.len(),
        a.out.display(),
        summary.bytes
    );
    Ok(())
}

/// The CSV header for samples of `channels` channels.
pub fn csv_header(channels: usize) -> Vec<String> {
    let mut cols: Vec<String> = ["rig", "dataset", "index", "stamp_ns", "t_max_ms"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    cols.extend((0..channels).map(|c| format!("t{c}_pct")));
    for c in [
        "x_mm",
        "y_mm",
        "z_mm",
        "qw",
        "qx",
        "qy",
        "qz",
        "yaw_deg",
        "pitch_deg",
        "roll_deg",
    ] {
        cols.push(c.into());
    }
    for s in ["green", "red", "blue"] {
        for a in ["x", "y", "z"] {
            cols.push(format!("{s}_{a}_mm"));
        }
    }
    for c in [
        "reprojection_px",
        "settle_ms",
        "pressure_bar",
        "temperature_c",
        "payload_g",
        "source",
    ] {
        cols.push(c.into());
    }
    cols
}

/// One sample as a CSV record (times padded or cut to `channels`).
pub fn csv_row(s: &DatasetSample, channels: usize) -> Vec<String> {
    let mut f: Vec<String> = vec![
        s.rig.clone(),
        s.dataset.clone(),
        s.index.to_string(),
        s.stamp_ns.to_string(),
        s.t_max_ms.to_string(),
    ];
    f.extend((0..channels).map(|c| s.times_pct.get(c).copied().unwrap_or(0.0).to_string()));
    let tail = [
        s.reprojection_px,
        s.settle_ms,
        s.meta.pressure_bar,
        s.meta.temperature_c,
        s.meta.payload_g,
    ];
    let nums = s
        .position_mm
        .iter()
        .chain(&s.quaternion_wxyz)
        .chain(&s.euler_zyx_deg)
        .chain(&s.spheres_mm.green)
        .chain(&s.spheres_mm.red)
        .chain(&s.spheres_mm.blue)
        .chain(&tail);
    f.extend(nums.map(|x| x.to_string()));
    f.push(s.source.to_string());
    f
}

/// `paulctl dataset export --csv`.
pub fn export(a: &ExportArgs) -> anyhow::Result<()> {
    let (samples, _, _) = gather(&a.files)?;
    let channels = samples.iter().map(|s| s.times_pct.len()).max().unwrap_or(9);
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record(csv_header(channels))?;
    for s in &samples {
        csv.write_record(csv_row(s, channels))?;
    }
    let text = csv.into_inner().context("writing the CSV")?;
    if a.csv == Path::new("-") {
        std::io::stdout().write_all(&text)?;
    } else {
        std::fs::write(&a.csv, text).with_context(|| format!("writing {}", a.csv.display()))?;
        eprintln!("wrote {} samples to {}", samples.len(), a.csv.display());
    }
    Ok(())
}
