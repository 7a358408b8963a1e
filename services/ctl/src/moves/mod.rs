//! `paulctl move` and `paulctl path`: the arm to a target pose, open loop
//! (inverse kinematics, then the valves) or closed loop (corrected from the
//! poses the cameras measure), and through a list of targets without
//! returning to zero.
//!
//! - [`mover`]: the rig as a move sees it, and one move from start to end;
//! - [`correct`]: the closed-loop rule, plain and unit-tested;
//! - [`held`]: whether the bench held the times a pose was measured at;
//! - [`targets`]: path files (CSV or JSON), read whole before anything moves.

pub mod correct;
pub mod held;
pub mod mover;
pub mod targets;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::msg::{MoveEnd, MoveReport, MoveTarget, Pose, ValveCommand};
use paul_common::runner::ServiceArgs;
use paul_common::session::Participant;
use paul_common::LoadedConfig;
use tokio::sync::watch;

use crate::campaign::PoseArg;
pub use mover::{MoveOptions, Mover};

/// How a move is steered: shared by `move`, `path` and the experiments.
#[derive(Debug, Clone, clap::Args)]
pub struct SteerArgs {
    /// After the open-loop move, correct from the measured error (a few
    /// steps, each re-solved from the current state).
    #[arg(long)]
    pub closed_loop: bool,
    /// Closed loop: stop within this distance of the target, mm.
    #[arg(long = "tol-mm", default_value_t = 1.0)]
    pub tol_mm: f64,
    /// Closed loop: most correction steps after the open-loop move.
    #[arg(long, default_value_t = 4)]
    pub max_steps: usize,
    /// Where measured poses come from: the cameras' beacon, or (simulated
    /// rig) the simulated truth.
    #[arg(long, value_enum, default_value = "beacon")]
    pub pose_source: PoseArg,
    /// Stop a move when the pose stream or the gateway is silent this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub wait_s: f64,
}

impl SteerArgs {
    pub fn options(&self, from_zero: bool) -> MoveOptions {
        MoveOptions {
            closed_loop: self.closed_loop,
            tol_mm: self.tol_mm,
            max_corrections: self.max_steps,
            from_zero,
            ..MoveOptions::default()
        }
    }
}

/// `paulctl move`.
#[derive(Debug, Clone, clap::Args)]
pub struct MoveArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Target tip position x,y,z in the rig frame, mm (e.g. `20,-10,-375`).
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub position: Vec<f64>,
    /// Target orientation, Z-Y-X Euler degrees yaw,pitch,roll.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub euler: Option<Vec<f64>>,
    /// Move from the current state (transition factor) instead of venting to zero first.
    #[arg(long)]
    pub from_here: bool,
    #[command(flatten)]
    pub steer: SteerArgs,
    /// Print the move's JSON report.
    #[arg(long)]
    pub json: bool,
}

/// `paulctl path`.
#[derive(Debug, Clone, clap::Args)]
pub struct PathArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Targets, CSV (`x,y,z[,yaw,pitch,roll]` per line) or JSON.
    pub file: PathBuf,
    #[command(flatten)]
    pub steer: SteerArgs,
    /// Print the moves' JSON reports (a list).
    #[arg(long)]
    pub json: bool,
    /// Also write the moves' JSON reports (a list) to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// A watch that turns true on Ctrl-C.
pub fn ctrl_c_stop() -> watch::Receiver<bool> {
    let (tx, rx) = watch::channel(false);
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            let _ = tx.send(true);
        }
    });
    rx
}

/// Joins the rig and opens a [`Mover`] on it.
pub async fn open_mover(
    service: &ServiceArgs,
    cfg: &LoadedConfig,
    steer: &SteerArgs,
) -> anyhow::Result<Mover> {
    let session = paul_common::session::open(cfg, Participant::Tool, &service.zenoh)
        .await
        .map_err(|e| anyhow::anyhow!("joining the rig's zenoh network: {e}"))?;
    let keys = paul_common::Keys::new(cfg.rig.rig.namespace.clone());
    for service in ["valves", "solver"] {
        crate::alive::require_alive(&session, &keys, service).await?;
    }
    if matches!(steer.pose_source, PoseArg::Beacon) {
        crate::alive::require_alive(&session, &keys, "triangulator").await?;
        crate::alive::require_cameras(&session, &keys, 2).await?;
    }
    let mut mover = Mover::open(
        session,
        cfg,
        steer.pose_source.into(),
        Duration::from_secs_f64(steer.wait_s.max(0.5)),
        ctrl_c_stop(),
    )
    .await?;
    if matches!(steer.pose_source, PoseArg::Beacon) {
        // The cameras see the beacon only when its LEDs are lit.
        mover
            .command(&ValveCommand::Led { rgb: [255; 3] })
            .await
            .map_err(|e| anyhow::anyhow!("lighting the beacon's LEDs: {e}"))?;
    }
    Ok(mover)
}

/// Runs `paulctl move`.
pub async fn run_move(a: MoveArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let three = |name: &str, v: &[f64]| -> anyhow::Result<[f64; 3]> {
        <[f64; 3]>::try_from(v).map_err(|_| {
            anyhow::anyhow!(
                "--{name}: expected three numbers separated by commas, got {}",
                v.len()
            )
        })
    };
    let target = MoveTarget {
        position_mm: three("position", &a.position)?,
        euler_zyx_deg: a.euler.as_deref().map(|e| three("euler", e)).transpose()?,
    };
    let mut mover = open_mover(&a.service, cfg, &a.steer).await?;
    let report = mover
        .move_to(target, &a.steer.options(!a.from_here))
        .await?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", describe(&report));
    }
    Ok(exit_code(&report))
}

/// Runs `paulctl path`: every target checked with the solver before anything moves.
pub async fn run_path(a: PathArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let targets = targets::read(&a.file)?;
    let mut mover = open_mover(&a.service, cfg, &a.steer).await?;
    let opts = a.steer.options(false);
    let mut unreachable = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        let ik = mover.solve(t, t.position_mm, None, &opts).await?;
        if !ik.reachable {
            unreachable.push(format!(
                "target {} {}: nearest reachable {} (predicted error {:.1} mm)",
                i + 1,
                show3(t.position_mm),
                show3(ik.predicted.position_mm),
                ik.predicted_error_mm
            ));
        }
    }
    if !unreachable.is_empty() {
        anyhow::bail!(
            "{}: nothing was moved; unreachable targets:\n  {}",
            a.file.display(),
            unreachable.join("\n  ")
        );
    }
    let mut reports = Vec::new();
    for (i, t) in targets.iter().enumerate() {
        let r = mover.move_to(*t, &opts).await?;
        if !a.json {
            println!("point {}/{}:", i + 1, targets.len());
            print!("{}", describe(&r));
        }
        let stop = matches!(r.end, MoveEnd::Stopped(_));
        reports.push(r);
        if stop {
            break;
        }
    }
    if let Some(out) = &a.out {
        std::fs::write(out, serde_json::to_string_pretty(&reports)?)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&reports)?);
    } else {
        let errors: Vec<f64> = reports
            .iter()
            .filter_map(|r| r.last().map(|s| s.error_mm))
            .collect();
        let mean = errors.iter().sum::<f64>() / errors.len().max(1) as f64;
        println!(
            "path: {} of {} points reached, mean error {mean:.2} mm",
            errors.len(),
            targets.len()
        );
    }
    Ok(reports
        .iter()
        .map(exit_code)
        .max_by_key(|c| *c != ExitCode::SUCCESS)
        .unwrap_or(ExitCode::SUCCESS))
}

fn exit_code(r: &MoveReport) -> ExitCode {
    match r.end {
        MoveEnd::Unreachable | MoveEnd::Stopped(_) => ExitCode::FAILURE,
        _ => ExitCode::SUCCESS,
    }
}

/// `x, y, z` with one decimal.
pub fn show3(v: [f64; 3]) -> String {
    format!("{:.1}, {:.1}, {:.1}", v[0], v[1], v[2])
}

fn show_pose(p: &Pose) -> String {
    format!(
        "{} mm  euler {} deg",
        show3(p.position_mm),
        show3(p.euler_zyx_deg)
    )
}

/// A move as a person reads it: target, prediction, each step, the end.
pub fn describe(r: &MoveReport) -> String {
    let mut out = format!("  target     {} mm", show3(r.target.position_mm));
    if let Some(e) = r.target.euler_zyx_deg {
        out += &format!("  euler {} deg", show3(e));
    }
    out += &format!(
        "\n  predicted  {}  (solver's error {:.2} mm)\n",
        show_pose(&r.predicted),
        r.predicted_error_mm
    );
    for (i, s) in r.steps.iter().enumerate() {
        let what = if i == 0 { "open loop" } else { "correction" };
        out += &format!(
            "  step {i} ({what:>10})  reached {}  error {:.2} mm",
            show_pose(&s.reached),
            s.error_mm
        );
        if let Some(d) = s.error_deg {
            out += &format!(" {d:.1} deg");
        }
        out += "\n";
    }
    out += &match &r.end {
        MoveEnd::OpenLoop => "  open loop: done\n".to_string(),
        MoveEnd::Tolerance => format!(
            "  closed loop: within tolerance after {} corrections\n",
            r.corrections()
        ),
        MoveEnd::NoImprovement => format!(
            "  closed loop: stopped after {} corrections (the last did not help)\n",
            r.corrections()
        ),
        MoveEnd::StepLimit => format!(
            "  closed loop: step limit ({} corrections)\n",
            r.corrections()
        ),
        MoveEnd::Unreachable => format!(
            "  unreachable: the nearest reachable pose is {} ({:.1} mm away); nothing was driven\n",
            show_pose(&r.predicted),
            r.predicted_error_mm
        ),
        MoveEnd::Stopped(why) => format!("  stopped: {why}\n"),
    };
    out
}
