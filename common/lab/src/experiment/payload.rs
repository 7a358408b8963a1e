//! `payload`: the paper's weight-carrying experiment. The same random time
//! vectors are driven (each from zero) unloaded and then under each payload;
//! the error of a loaded point is its distance from where the unloaded arm
//! went, and, as the paper compared, from the forward model's prediction.
//! On the simulated rig the payload is hung through `<ns>/sim/control`; on a
//! real rig the command asks the person at the rig to hang each weight.

use std::time::Duration;

use paul_common::msg::{Method, SimControl, SimFaults, Vec3};
use paul_rig::times::{times_for, TimeRules};

use super::{paper, progress, stats, Context, During, ExperimentError};
use crate::report::Markdown;
use paul_common::query::query;

/// Options of `payload`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Points (random time vectors under the paper's rules).
    #[arg(long, default_value_t = 10)]
    pub points: usize,
    /// Payloads, g (the paper's by default).
    #[arg(long, value_delimiter = ',', default_values_t = paper::PAYLOAD_G)]
    pub grams: Vec<f64>,
    /// Seed of the random time vectors.
    #[arg(long, default_value_t = 5)]
    pub seed: u64,
    /// Longest time drawn, ms (default: the rig's t_max_ms).
    #[arg(long)]
    pub t_max_ms: Option<f64>,
}

/// Hangs `grams` at the tip: the simulated rig's control, or a person.
async fn hang(
    session: &zenoh::Session,
    keys: &paul_common::Keys,
    grams: f64,
) -> Result<(), ExperimentError> {
    let r: Result<SimFaults, _> = query(
        session,
        &keys.sim_control(),
        &SimControl::Payload { grams },
        Duration::from_secs(3),
    )
    .await;
    match r {
        Ok(_) => Ok(()),
        Err(_) => {
            eprintln!("hang {grams} g at the tip (no simulated rig answers), then press Enter");
            let mut line = String::new();
            std::io::stdin()
                .read_line(&mut line)
                .during("reading the answer from the terminal")?;
            Ok(())
        }
    }
}

/// Runs `payload`.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    let cfg = &ctx.cfg.rig;
    let rules = TimeRules {
        t_max_ms: a.t_max_ms.unwrap_or(cfg.rig.t_max_ms),
        ..TimeRules::of_rig(cfg)
    };
    let vectors: Vec<Vec<f64>> = (0..a.points as u64)
        .map(|i| times_for(&rules, a.seed, i))
        .collect();
    let mut mover = super::rig::open_rig(ctx, "payload").await?;
    let (session, keys) = (mover.session().clone(), mover.keys().clone());
    let mut predicted = Vec::new();
    for t in &vectors {
        predicted.push(
            mover
                .predict(t, Method::Default)
                .await
                .during("asking the solver for its prediction")?
                .position_mm,
        );
    }
    let loads: Vec<f64> = std::iter::once(0.0)
        .chain(a.grams.iter().copied())
        .collect();
    let bar = progress((loads.len() * vectors.len()) as u64, "payload");
    let mut reached: Vec<Vec<Vec3>> = Vec::new();
    for &g in &loads {
        bar.set_message(format!("payload {g} g"));
        hang(&session, &keys, g).await?;
        let mut at = Vec::new();
        for (i, t) in vectors.iter().enumerate() {
            match mover.drive_from_zero(t).await {
                Ok((pose, _)) => at.push(pose.position_mm),
                Err(why) if why.ends_run => {
                    return Err(why.during(format!("payload {g} g, point {i}")).into())
                }
                Err(why) => {
                    bar.println(format!("payload {g} g, point {i}: not measured: {why}"));
                    at.push([f64::NAN; 3]);
                }
            }
            bar.inc(1);
        }
        reached.push(at);
    }
    bar.finish_and_clear();
    hang(&session, &keys, 0.0).await?;
    let _ = mover.empty().await;
    write_report(ctx, &loads, &vectors, &predicted, &reached)
}

fn write_report(
    ctx: &Context<'_>,
    loads: &[f64],
    vectors: &[Vec<f64>],
    predicted: &[Vec3],
    reached: &[Vec<Vec3>],
) -> Result<String, ExperimentError> {
    let d = paul_common::geometry::distance_mm;
    let unloaded = &reached[0];
    let mut rows = Vec::new();
    let mut csv = Vec::new();
    let mut boxes = Vec::new();
    for (k, &g) in loads.iter().enumerate() {
        let vs_unloaded: Vec<f64> = (0..vectors.len())
            .map(|i| d(reached[k][i], unloaded[i]))
            .collect();
        let vs_model: Vec<f64> = (0..vectors.len())
            .map(|i| d(reached[k][i], predicted[i]))
            .collect();
        for i in 0..vectors.len() {
            let mut v = vec![g, i as f64];
            v.extend(reached[k][i]);
            v.extend([vs_unloaded[i], vs_model[i]]);
            v.extend(&vectors[i]);
            csv.push(v);
        }
        let paper_mean = paper::PAYLOAD_G
            .iter()
            .position(|&p| p == g)
            .map_or("-".to_string(), |i| {
                format!("{:.2}", paper::PAYLOAD_MEAN_MM[i])
            });
        let (su, sm) = (stats(&vs_unloaded), stats(&vs_model));
        rows.push(vec![
            format!("{g}"),
            format!("{:.2}", su.mean),
            format!("{:.2}", su.median),
            format!("{:.2}", su.max),
            format!("{:.2}", sm.mean),
            paper_mean,
        ]);
        if g > 0.0 {
            boxes.push((format!("{g} g"), vs_unloaded));
        }
    }
    let report = &ctx.report;
    report.box_plot(
        "payload.png",
        "Error with a payload against the unloaded arm",
        "error (mm)",
        &boxes,
    )?;
    let mut header = vec![
        "payload_g",
        "point",
        "x",
        "y",
        "z",
        "error_vs_unloaded_mm",
        "error_vs_model_mm",
    ];
    let names: Vec<String> = (0..vectors.first().map_or(0, Vec::len))
        .map(|c| format!("t{c}_ms"))
        .collect();
    header.extend(names.iter().map(String::as_str));
    report.csv("payload.csv", &header, &csv)?;
    let table_header = [
        "payload g",
        "mean mm (vs unloaded)",
        "median mm",
        "max mm",
        "mean mm (vs model)",
        "paper mean mm",
    ];
    let mut md = Markdown::default();
    md.heading(1, "Weight carrying (payload)");
    md.paragraph(&format!(
        "{} random time vectors under the paper's rules, each driven from zero unloaded and then \
         under each payload (a point whose pose could not be measured is left out). The error of a loaded point is its distance from the point the \
         unloaded arm reached with the same times; \"vs model\" is the distance from the solver's \
         forward prediction (the paper's comparison; at 0 g it is the model's own error).",
        vectors.len()
    ));
    md.table(&table_header, &rows);
    md.image("payload box plot", "payload.png");
    md.paragraph(
        "The paper (section 5.4) found two groups: 55 and 90 g near the unloaded model's error, \
         130 and 155 g clearly worse.",
    );
    md.paragraph("Every point: `payload.csv`.");
    report.markdown(&md)?;
    let mut out = String::from("payload:\n");
    for r in &rows {
        out += &format!(
            "  {:>5} g: mean {:>6} mm vs unloaded (median {}, max {}), {:>6} mm vs model; paper {}\n",
            r[0], r[1], r[2], r[3], r[4], r[5]
        );
    }
    Ok(out)
}
