//! `paulctl move`, `paulctl path` and `paulctl motion`: clients of the
//! motion service (`paul-motion`, `<ns>/motion/*`), which makes every move,
//! through the lab's [`Motion`] handle; and how a person reads a move.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::geometry::show3;
use paul_common::motion::{join_rig, Motion, SteerArgs};
use paul_common::msg::{
    MotionInfo, MoveEnd, MoveReport, MoveRequest, MoveTarget, PathReport, PathRequest, Pose,
};
use paul_common::query::query;
use paul_common::runner::ServiceArgs;
use paul_common::shape::{Shape, ShapeKind};
use paul_common::{Keys, LoadedConfig};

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
    /// Targets, CSV (`x,y,z[,yaw,pitch,roll]` per line) or JSON; or leave
    /// it out and give `--shape`.
    #[arg(required_unless_present = "shape", conflicts_with = "shape")]
    pub file: Option<PathBuf>,
    /// Draw a shape instead, in the horizontal plane through `--center`.
    #[arg(long, value_enum, requires_all = ["size", "center"])]
    pub shape: Option<ShapeKind>,
    /// The shape's size, mm: a square's or triangle's side, a circle's diameter.
    #[arg(long)]
    pub size: Option<f64>,
    /// The shape's centre x,y,z, mm (e.g. `0,0,-380`).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub center: Option<Vec<f64>>,
    /// Points along the shape's outline, evenly spaced (default 20).
    #[arg(long)]
    pub points: Option<usize>,
    #[command(flatten)]
    pub steer: SteerArgs,
    /// Print the path's JSON report.
    #[arg(long)]
    pub json: bool,
    /// Also write the moves' JSON reports (a list) to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// `paulctl motion`.
#[derive(Debug, Clone, clap::Args)]
pub struct MotionArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: MotionCmd,
}

/// What `paulctl motion` does.
#[derive(Debug, Clone, clap::Subcommand)]
pub enum MotionCmd {
    /// End the running move or path at once (the arm is left where it is).
    Stop,
    /// The move in progress, if any, and the figures of the last ones.
    Info {
        /// Print the JSON reply.
        #[arg(long)]
        json: bool,
    },
}

fn three(name: &str, v: &[f64]) -> anyhow::Result<[f64; 3]> {
    <[f64; 3]>::try_from(v).map_err(|_| {
        anyhow::anyhow!(
            "--{name}: expected three numbers separated by commas, got {}",
            v.len()
        )
    })
}

/// Runs `paulctl move`.
pub async fn run_move(a: MoveArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let target = MoveTarget {
        position_mm: three("position", &a.position)?,
        euler_zyx_deg: a.euler.as_deref().map(|e| three("euler", e)).transpose()?,
    };
    let mut motion = Motion::open(&a.service, cfg, &a.steer).await?;
    let mut req = MoveRequest::new(target, a.steer.steering());
    req.from_here = a.from_here;
    let report = motion.move_to(&req).await?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", describe(&report));
    }
    Ok(exit_code(&report))
}

/// The path request of `paulctl path`: a file's targets, or a shape.
pub fn path_request(a: &PathArgs) -> anyhow::Result<PathRequest> {
    let mut req = PathRequest {
        targets: Vec::new(),
        shape: None,
        steer: a.steer.steering(),
        unknown: Default::default(),
    };
    match (&a.file, a.shape) {
        (Some(file), _) => req.targets = paul_common::path_file::read(file)?,
        (None, Some(kind)) => {
            let shape = Shape {
                kind,
                size_mm: a.size.unwrap_or(f64::NAN),
                center_mm: three("center", a.center.as_deref().unwrap_or_default())?,
                points: a.points,
            };
            shape
                .validate()
                .map_err(|e| anyhow::anyhow!("--shape {kind:?}: {e}"))?;
            req.shape = Some(shape);
        }
        (None, None) => anyhow::bail!("give a path file or --shape"),
    }
    Ok(req)
}

/// Runs `paulctl path`: every target checked with the solver before anything moves.
pub async fn run_path(a: PathArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let req = path_request(&a)?;
    let mut motion = Motion::open(&a.service, cfg, &a.steer).await?;
    let what = match &a.file {
        Some(f) => f.display().to_string(),
        None => "the shape".to_string(),
    };
    let report = motion
        .path(&req)
        .await
        .with_context(|| format!("{what}: the path"))?;
    if let Some(out) = &a.out {
        std::fs::write(out, serde_json::to_string_pretty(&report.moves)?)
            .with_context(|| format!("writing {}", out.display()))?;
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", describe_path(&report));
    }
    Ok(report
        .moves
        .iter()
        .map(exit_code)
        .max_by_key(|c| *c != ExitCode::SUCCESS)
        .unwrap_or(ExitCode::SUCCESS))
}

/// Runs `paulctl motion stop|info`.
pub async fn run_motion(a: MotionArgs, cfg: &LoadedConfig) -> anyhow::Result<ExitCode> {
    let session = join_rig(&a.service, cfg).await?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    paul_common::alive::require_alive(&session, &keys, "motion").await?;
    let info: MotionInfo = query(
        &session,
        &keys.service_info("motion"),
        &(),
        Duration::from_secs(5),
    )
    .await?;
    match a.cmd {
        MotionCmd::Stop => match &info.running {
            Some(job) => {
                session
                    .put(keys.motion_stop(), "paulctl motion stop")
                    .await
                    .map_err(|e| anyhow::anyhow!("putting {}: {e}", keys.motion_stop()))?;
                println!("stopping {job}");
            }
            None => {
                println!("nothing is running: nothing to stop");
            }
        },
        MotionCmd::Info { json: true } => println!("{}", serde_json::to_string_pretty(&info)?),
        MotionCmd::Info { json: false } => {
            match &info.running {
                Some(job) => println!("running: {job}"),
                None => println!("running: nothing"),
            }
            for j in &info.last {
                let err = j
                    .error_mm
                    .map(|e| format!(", error {e:.2} mm"))
                    .unwrap_or_default();
                println!(
                    "{}: {} ({}; {} steps{err}, {:.1} s)",
                    j.job, j.what, j.end, j.steps, j.seconds
                );
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn exit_code(r: &MoveReport) -> ExitCode {
    match r.end {
        MoveEnd::Unreachable | MoveEnd::Stopped(_) => ExitCode::FAILURE,
        _ => ExitCode::SUCCESS,
    }
}

fn show_pose(p: &Pose) -> String {
    format!(
        "{} mm  euler {} deg",
        show3(p.position_mm),
        show3(p.euler_zyx_deg)
    )
}

/// A path as a person reads it: each point, then its figures.
pub fn describe_path(r: &PathReport) -> String {
    let mut out = String::new();
    for (i, m) in r.moves.iter().enumerate() {
        out += &format!("point {}/{}:\n{}", i + 1, r.targets, describe(m));
    }
    let mean = r.error_mm.map_or(f64::NAN, |e| e.mean);
    out += &format!(
        "path: {} of {} points reached, mean error {mean:.2} mm\n",
        r.moves.iter().filter(|m| m.last().is_some()).count(),
        r.targets
    );
    if let (Some(o), Some(s)) = (r.outline_mm, &r.shape) {
        out += &format!(
            "shape: {:?} of {} mm, reached points {:.2} mm from its outline (mean), {:.2} mm at most\n",
            s.kind, s.size_mm, o.mean, o.max
        );
    }
    out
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
        let what = if i == 0 {
            "open loop"
        } else if s.back_to_best {
            "best again"
        } else {
            "correction"
        };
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
    let corrections = r.corrections();
    let back = if r.steps.last().is_some_and(|s| s.back_to_best) {
        ", then back to the best step's times"
    } else {
        ""
    };
    out += &match &r.end {
        MoveEnd::OpenLoop => "  open loop: done\n".to_string(),
        MoveEnd::Tolerance => {
            format!("  closed loop: within tolerance after {corrections} corrections\n")
        }
        MoveEnd::NoImprovement => format!(
            "  closed loop: stopped after {corrections} corrections (the last 3 did not help){back}\n"
        ),
        MoveEnd::StepLimit => {
            format!("  closed loop: step limit ({corrections} corrections){back}\n")
        }
        MoveEnd::Unreachable => format!(
            "  unreachable: the nearest reachable pose is {} ({:.1} mm away); nothing was driven\n",
            show_pose(&r.predicted),
            r.predicted_error_mm
        ),
        MoveEnd::Stopped(why) => format!("  stopped: {why}\n"),
    };
    out
}
