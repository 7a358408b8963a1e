//! `factors`: the deflation and transition factors swept, so a lab can
//! recalibrate them for its own line pressure. For pairs of states A → B
//! with the same bladders inflated, B is first reached from zero (where the
//! dataset says B lands); then, for each candidate factor, A from zero and
//! the raw valve moves to B scaled by the candidate. The error of a factor is
//! the distance between that arrival and B reached from zero.
//! - transition: B above A, inflations of (B − A) × factor;
//! - deflation: B below A, exhausts of (A − B) × transition × factor (the
//!   gateway multiplies an exhaust by its own deflation factor; the command
//!   sends the ratio).

use paul_common::msg::{ValveCommand, Vec3};
use paul_rig::times::{times_for, TimeRules};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{paper, progress, stats, Context, ExperimentError};
use crate::report::Markdown;
use paul_common::motion::{Motion, StepError};

/// Options of `factors`.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Pairs of states per sweep.
    #[arg(long, default_value_t = 4)]
    pub pairs: usize,
    /// Transition factors tried.
    #[arg(long, value_delimiter = ',', default_values_t = [1.0, 1.1, 1.2, 1.3, 1.4])]
    pub transition: Vec<f64>,
    /// Deflation factors tried.
    #[arg(long, value_delimiter = ',', default_values_t = [1.2, 1.3, 1.45, 1.6, 1.75])]
    pub deflation: Vec<f64>,
    /// Seed of the random time vectors.
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
}

/// Which factor a sweep varies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sweep {
    Transition,
    Deflation,
}

/// A pair of states: from `a` to `b`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pair {
    pub a: Vec<f64>,
    pub b: Vec<f64>,
}

/// Pairs whose move is all inflation (transition) or all exhaust
/// (deflation), 40–200 ms per inflated bladder, within `t_max`.
pub fn pairs(rules: &TimeRules, sweep: Sweep, n: usize, seed: u64) -> Vec<Pair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let half = TimeRules {
        t_max_ms: rules.t_max_ms * 0.5,
        ..*rules
    };
    (0..n as u64)
        .map(|i| {
            let base = times_for(&half, seed, i);
            let delta: Vec<f64> = base
                .iter()
                .map(|&t| {
                    if t > 0.0 {
                        rng.gen_range(40.0..200.0f64).floor()
                    } else {
                        0.0
                    }
                })
                .collect();
            match sweep {
                // A at most half of t_max, B above it.
                Sweep::Transition => Pair {
                    b: base.iter().zip(&delta).map(|(t, d)| t + d).collect(),
                    a: base,
                },
                // A above B by delta: B = base, A = base + delta.
                Sweep::Deflation => Pair {
                    a: base.iter().zip(&delta).map(|(t, d)| t + d).collect(),
                    b: base,
                },
            }
        })
        .map(|mut p| {
            // A bladder with a tiny time is not inflated: keep both at zero.
            for c in 0..p.a.len() {
                if p.a[c].min(p.b[c]) < 1.0 {
                    p.a[c] = 0.0;
                    p.b[c] = 0.0;
                }
            }
            p
        })
        .collect()
}

/// The raw valve commands taking the arm from `a` to `b` with `factor`.
pub fn moves(
    pair: &Pair,
    sweep: Sweep,
    factor: f64,
    safety: &paul_common::config::SafetySection,
) -> Vec<ValveCommand> {
    pair.a
        .iter()
        .zip(&pair.b)
        .enumerate()
        .filter(|(_, (a, b))| (*b - *a).abs() >= 0.5)
        .map(|(channel, (a, b))| match sweep {
            Sweep::Transition => ValveCommand::Inflate {
                channel,
                ms: ((b - a) * factor).round(),
            },
            Sweep::Deflation => ValveCommand::Exhaust {
                channel,
                ms: ((a - b) * safety.transition_factor * factor / safety.deflation_factor).round(),
            },
        })
        .collect()
}

async fn arrive(mover: &mut Motion, pair: &Pair, cmds: &[ValveCommand]) -> Result<Vec3, StepError> {
    mover.empty().await?;
    mover.drive(&pair.a).await?;
    for c in cmds {
        mover.command(c).await?;
    }
    Ok(mover.measure().await?.position_mm)
}

/// One sweep: `(factor, errors over the pairs)`.
async fn sweep(
    mover: &mut Motion,
    ctx: &Context<'_>,
    which: Sweep,
    pairs: &[Pair],
    factors: &[f64],
    bar: &indicatif::ProgressBar,
) -> Result<Vec<(f64, Vec<f64>)>, ExperimentError> {
    let mut errors: Vec<(f64, Vec<f64>)> = factors.iter().map(|&f| (f, Vec::new())).collect();
    for pair in pairs {
        let reference = match mover.drive_from_zero(&pair.b).await {
            Ok((pose, _)) => pose.position_mm,
            Err(why) if why.ends_run => return Err(why.into()),
            // Not measured: this pair's trials count as missing.
            Err(_) => [f64::NAN; 3],
        };
        bar.inc(1);
        for (f, errs) in errors.iter_mut() {
            let cmds = moves(pair, which, *f, &ctx.cfg.rig.safety);
            let at = match arrive(mover, pair, &cmds).await {
                Ok(at) => at,
                Err(e) if e.ends_run => return Err(e.into()),
                Err(_) => [f64::NAN; 3],
            };
            errs.push(paul_common::geometry::distance_mm(at, reference));
            bar.inc(1);
        }
    }
    Ok(errors)
}

/// Runs `factors`.
pub async fn run(a: &Args, ctx: &Context<'_>) -> Result<String, ExperimentError> {
    let cfg = &ctx.cfg.rig;
    let rules = TimeRules::of_rig(cfg);
    let mut mover = super::rig::open_rig(ctx, "factors").await?;
    let total = a.pairs * (2 + a.transition.len() + a.deflation.len());
    let bar = progress(total as u64, "factors");
    let tp = pairs(&rules, Sweep::Transition, a.pairs, a.seed);
    let dp = pairs(&rules, Sweep::Deflation, a.pairs, a.seed + 1);
    bar.set_message("transition factor");
    let t = sweep(&mut mover, ctx, Sweep::Transition, &tp, &a.transition, &bar).await?;
    bar.set_message("deflation factor");
    let d = sweep(&mut mover, ctx, Sweep::Deflation, &dp, &a.deflation, &bar).await?;
    bar.finish_and_clear();
    let _ = mover.empty().await;
    write_report(ctx, &t, &d)
}

/// The factor with the smallest mean error.
pub fn best(sweep: &[(f64, Vec<f64>)]) -> Option<f64> {
    sweep
        .iter()
        .map(|(f, e)| (*f, stats(e).mean))
        .filter(|(_, m)| m.is_finite())
        .min_by(|x, y| x.1.total_cmp(&y.1))
        .map(|(f, _)| f)
}

fn write_report(
    ctx: &Context<'_>,
    t: &[(f64, Vec<f64>)],
    d: &[(f64, Vec<f64>)],
) -> Result<String, ExperimentError> {
    let report = &ctx.report;
    let safety = &ctx.cfg.rig.safety;
    let mut md = Markdown::default();
    md.heading(1, "Deflation and transition factors (factors)");
    md.paragraph(
        "For pairs of states A → B with the same bladders inflated, B is reached from zero (where \
         the dataset says B lands); then A from zero and the raw valve moves to B scaled by each \
         candidate factor. A factor's error is the distance between that arrival and B from zero: \
         the right factor makes a transition land where the dataset's sample does.",
    );
    let mut csv = Vec::new();
    let mut out = String::from("factors:\n");
    for (name, sweep, configured, paper) in [
        (
            "transition",
            t,
            safety.transition_factor,
            paper::TRANSITION_FACTOR,
        ),
        (
            "deflation",
            d,
            safety.deflation_factor,
            paper::DEFLATION_FACTOR,
        ),
    ] {
        let points: Vec<(f64, f64, f64)> = sweep
            .iter()
            .map(|(f, e)| {
                let s = stats(e);
                (*f, s.mean, s.std)
            })
            .collect();
        let file = format!("{name}.png");
        report.sweep(
            &file,
            &format!("Error of a transition against the {name} factor"),
            &format!("{name} factor"),
            "error (mm)",
            &points,
        )?;
        let rows: Vec<Vec<String>> = points
            .iter()
            .map(|(f, m, s)| vec![format!("{f}"), format!("{m:.2}"), format!("{s:.2}")])
            .collect();
        for (f, e) in sweep {
            for (i, x) in e.iter().enumerate() {
                csv.push(vec![
                    if name == "transition" { 0.0 } else { 1.0 },
                    *f,
                    i as f64,
                    *x,
                ]);
            }
        }
        let best = best(sweep);
        let best_text = best.map_or("-".into(), |b| format!("{b}"));
        md.heading(2, &format!("The {name} factor"));
        md.table(&["factor", "mean error mm", "std mm"], &rows);
        md.paragraph(&format!(
            "Best: {best_text}; the rig file has {configured}, the paper {paper} (at 1.2 bar). \
             To recalibrate, set `safety.{name}_factor` in the rig file to the best value."
        ));
        md.image(name, &file);
        out += &format!(
            "  {name:<10}: best {best_text} (rig file {configured}, paper {paper}); {}\n",
            points
                .iter()
                .map(|(f, m, _)| format!("{f}: {m:.2} mm"))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    report.csv(
        "factors.csv",
        &[
            "sweep (0 transition, 1 deflation)",
            "factor",
            "pair",
            "error_mm",
        ],
        &csv,
    )?;
    md.paragraph("Every trial: `factors.csv`.");
    report.markdown(&md)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    const RULES: TimeRules = TimeRules::PAPER;

    #[test]
    fn transition_pairs_only_inflate_and_deflation_pairs_only_exhaust() {
        for p in pairs(&RULES, Sweep::Transition, 20, 3) {
            assert!(p.a.iter().zip(&p.b).all(|(a, b)| b >= a), "{p:?}");
            assert!(p.b.iter().all(|&b| b < 1000.0));
            for (a, b) in p.a.iter().zip(&p.b) {
                assert_eq!(*a == 0.0, *b == 0.0, "same bladders inflated: {p:?}");
            }
        }
        for p in pairs(&RULES, Sweep::Deflation, 20, 3) {
            assert!(p.a.iter().zip(&p.b).all(|(a, b)| b <= a), "{p:?}");
        }
    }

    #[test]
    fn moves_scale_by_the_candidate() {
        let safety = paul_common::config::SafetySection {
            budget_ms: 1000.0,
            max_inflated_per_segment: 2,
            deflation_factor: 1.45,
            transition_factor: 1.2,
            heartbeat_timeout_ms: 300,
            fill_together: false,
        };
        let p = Pair {
            a: vec![100.0, 0.0, 200.0],
            b: vec![200.0, 0.0, 250.0],
        };
        let m = moves(&p, Sweep::Transition, 1.2, &safety);
        assert_eq!(
            m,
            vec![
                ValveCommand::Inflate {
                    channel: 0,
                    ms: 120.0
                },
                ValveCommand::Inflate {
                    channel: 2,
                    ms: 60.0
                }
            ]
        );
        let back = Pair {
            a: p.b.clone(),
            b: p.a.clone(),
        };
        // The valve opens 100 × 1.2 × 1.45 ms: the gateway multiplies by its 1.45.
        let m = moves(&back, Sweep::Deflation, 1.45, &safety);
        assert_eq!(
            m[0],
            ValveCommand::Exhaust {
                channel: 0,
                ms: 120.0
            }
        );
    }

    #[test]
    fn the_best_factor_has_the_least_mean_error() {
        let s = vec![
            (1.0, vec![3.0, 4.0]),
            (1.2, vec![1.0, 2.0]),
            (1.4, vec![f64::NAN]),
        ];
        assert_eq!(best(&s), Some(1.2));
    }
}
