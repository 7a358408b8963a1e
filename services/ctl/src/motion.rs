//! `paulctl move`, `paulctl path` and `paulctl motion`: clients of the
//! motion service (`paul-motion`, `<ns>/motion/*`), which makes every move;
//! and [`Motion`], the experiments' handle on it: moves, the drive step
//! (vent, set, commands, measure) and the solver's predictions.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::msg::{
    DriveReply, DriveRequest, ErrorKind, FkReply, FkRequest, IkReply, IkRequest, JacobianSource,
    Method, MotionInfo, MoveEnd, MoveReport, MoveRequest, MoveTarget, PathReport, PathRequest,
    Pose, PoseSource, Steering, ValveCommand,
};
use paul_common::runner::ServiceArgs;
use paul_common::session::Participant;
use paul_common::shape::{Shape, ShapeKind};
use paul_common::{Keys, LoadedConfig};

use crate::query::{query, QueryError};

/// Longest a move may take, wall.
const MOVE_TIMEOUT: Duration = Duration::from_secs(30 * 60);
/// Longest a path may take, wall.
const PATH_TIMEOUT: Duration = Duration::from_secs(12 * 3600);
/// Longest a drive step or a solver query may take, wall.
const STEP_TIMEOUT: Duration = Duration::from_secs(5 * 60);
/// How long a solver still fitting its model is waited for.
const MODEL_WAIT: Duration = Duration::from_secs(60);

/// How a move is steered: shared by `move`, `path` and the experiments.
#[derive(Debug, Clone, clap::Args)]
pub struct SteerArgs {
    /// After the open-loop move, correct from the measured error (a few
    /// steps, each from zero along the model's Jacobian).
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
    pub pose_source: PoseSource,
    /// Closed loop: the forward model's Jacobian from the solver's model
    /// itself (analytic, one query a step) or by finite differences (one
    /// query per inflated bladder more).
    #[arg(long, value_enum, default_value = "analytic")]
    pub jacobian: JacobianSource,
    /// Stop a move when the pose stream, the gateway or the solver is
    /// silent this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub wait_s: f64,
}

impl SteerArgs {
    /// The request's steering fields.
    pub fn steering(&self) -> Steering {
        Steering {
            closed_loop: self.closed_loop,
            tol_mm: self.tol_mm,
            max_steps: self.max_steps,
            pose_source: self.pose_source,
            jacobian: self.jacobian,
            wait_s: self.wait_s,
            ..Steering::default()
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

/// The experiments' and commands' handle on the motion service and the solver.
pub struct Motion {
    session: zenoh::Session,
    keys: Keys,
    pose_source: PoseSource,
    wait_s: f64,
    current: Vec<f64>,
}

/// Joins the rig's zenoh network as a tool.
async fn join(service: &ServiceArgs, cfg: &LoadedConfig) -> anyhow::Result<zenoh::Session> {
    paul_common::session::open(cfg, Participant::Tool, &service.zenoh)
        .await
        .map_err(|e| anyhow::anyhow!("joining the rig's zenoh network: {e}"))
}

impl Motion {
    /// Joins the rig and checks that the motion service, and what it needs,
    /// are there.
    pub async fn open(
        service: &ServiceArgs,
        cfg: &LoadedConfig,
        steer: &SteerArgs,
    ) -> anyhow::Result<Self> {
        Self::join(
            service,
            cfg,
            steer.pose_source,
            steer.wait_s,
            &["motion", "valves", "solver"],
        )
        .await
    }

    /// Joins the rig, checking that `services` (and, for the beacon's
    /// poses, the triangulator and two cameras) are alive.
    pub async fn join(
        service: &ServiceArgs,
        cfg: &LoadedConfig,
        pose_source: PoseSource,
        wait_s: f64,
        services: &[&str],
    ) -> anyhow::Result<Self> {
        let session = join(service, cfg).await?;
        let keys = Keys::new(cfg.rig.rig.namespace.clone());
        for service in services {
            crate::alive::require_alive(&session, &keys, service).await?;
        }
        if pose_source == PoseSource::Beacon {
            crate::alive::require_alive(&session, &keys, "triangulator").await?;
            crate::alive::require_cameras(&session, &keys, 2).await?;
        }
        Ok(Self {
            session,
            keys,
            pose_source,
            wait_s,
            current: vec![0.0; cfg.rig.arm.channels()],
        })
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    /// The times the arm was last set to, ms.
    pub fn current(&self) -> &[f64] {
        &self.current
    }

    /// One query to the motion service, ended by a stop on Ctrl-C (then the
    /// service's answer, which says where it left the arm, still comes).
    async fn ask<R: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        req: &impl serde::Serialize,
        timeout: Duration,
    ) -> Result<R, QueryError> {
        let answer = query(&self.session, key, req, timeout);
        tokio::pin!(answer);
        tokio::select! {
            r = &mut answer => return r,
            _ = tokio::signal::ctrl_c() => {
                eprintln!("stopping the move (Ctrl-C): putting {}", self.keys.motion_stop());
                let _ = self.session.put(self.keys.motion_stop(), "ctrl-c").await;
            }
        }
        answer.await
    }

    /// One move through `<ns>/motion/move`.
    pub async fn move_to(&mut self, req: &MoveRequest) -> anyhow::Result<MoveReport> {
        let r: MoveReport = self
            .ask(&self.keys.motion_move(), req, MOVE_TIMEOUT)
            .await?;
        if let Some(s) = r.last() {
            self.current = s.times_ms.clone();
        }
        Ok(r)
    }

    /// A path through `<ns>/motion/path`.
    pub async fn path(&mut self, req: &PathRequest) -> anyhow::Result<PathReport> {
        Ok(self
            .ask(&self.keys.motion_path(), req, PATH_TIMEOUT)
            .await?)
    }

    /// One drive step through `<ns>/motion/drive`; the error carries the
    /// service's sentence (where it left the arm, what to do) and its kind.
    pub async fn drive_step(&mut self, req: DriveRequest) -> Result<DriveReply, StepError> {
        let req = DriveRequest {
            pose_source: self.pose_source,
            wait_s: self.wait_s,
            ..req
        };
        let r: DriveReply = self
            .ask(&self.keys.motion_drive(), &req, STEP_TIMEOUT)
            .await
            .map_err(|e| StepError::from_query(&e))?;
        self.current.clone_from(&r.times_ms);
        Ok(r)
    }

    fn step(from_zero: bool, times: Option<&[f64]>, measure: bool) -> DriveRequest {
        DriveRequest {
            from_zero,
            times_ms: times.map(<[f64]>::to_vec),
            commands: Vec::new(),
            measure,
            pose_source: PoseSource::Beacon,
            wait_s: Steering::default().wait_s,
        }
    }

    /// Vents to zero (every bladder empty).
    pub async fn empty(&mut self) -> Result<(), StepError> {
        self.drive_step(Self::step(true, None, false))
            .await
            .map(|_| ())
    }

    /// Vents to zero and measures the settled rest pose.
    pub async fn vent(&mut self) -> Result<Pose, StepError> {
        Self::pose(self.drive_step(Self::step(true, None, true)).await?)
    }

    /// The settled pose here (an error when the bench did not hold its times).
    pub async fn measure(&mut self) -> Result<Pose, StepError> {
        Self::pose(self.drive_step(Self::step(false, None, true)).await?)
    }

    /// An error when the bench latched a fault (and vented) since the last step.
    pub async fn held(&mut self) -> Result<(), StepError> {
        self.drive_step(Self::step(false, None, false))
            .await
            .map(|_| ())
    }

    /// Sets `times` from the current state and measures the settled pose.
    pub async fn drive(&mut self, times: &[f64]) -> Result<(Pose, u64), StepError> {
        let r = self
            .drive_step(Self::step(false, Some(times), true))
            .await?;
        let stamp = r.stamp_ns.unwrap_or_default();
        Ok((Self::pose(r)?, stamp))
    }

    /// One point from zero, as the dataset's samples were measured.
    pub async fn drive_from_zero(&mut self, times: &[f64]) -> Result<(Pose, u64), StepError> {
        let r = self.drive_step(Self::step(true, Some(times), true)).await?;
        let stamp = r.stamp_ns.unwrap_or_default();
        Ok((Self::pose(r)?, stamp))
    }

    /// Sends one raw valve command (the gateway's policy applies).
    pub async fn command(&mut self, cmd: &ValveCommand) -> Result<(), StepError> {
        let mut req = Self::step(false, None, false);
        req.commands.push(cmd.clone());
        self.drive_step(req).await.map(|_| ())
    }

    fn pose(r: DriveReply) -> Result<Pose, StepError> {
        r.pose.ok_or_else(|| StepError {
            detail: "the motion service measured no pose".into(),
            kind: None,
            ends_run: false,
        })
    }

    /// The solver's inverse kinematics for `target` at `aim`.
    pub async fn solve(
        &self,
        target: &MoveTarget,
        aim: [f64; 3],
        near: Option<&[f64]>,
        steer: &Steering,
    ) -> anyhow::Result<IkReply> {
        let req = IkRequest {
            position_mm: aim,
            quaternion_wxyz: None,
            euler_zyx_deg: target.euler_zyx_deg,
            current_times_ms: near.map(<[f64]>::to_vec),
            method: steer.method,
            mm_per_deg: steer.mm_per_deg,
        };
        self.ask_solver(&self.keys.solver_ik(), &req).await
    }

    /// The solver's forward prediction for `times`.
    pub async fn predict(&self, times: &[f64], method: Method) -> anyhow::Result<FkReply> {
        let req = FkRequest {
            times_ms: times.to_vec(),
            method: Some(method),
            jacobian: false,
        };
        self.ask_solver(&self.keys.solver_fk(), &req).await
    }

    /// One solver query, waiting up to [`MODEL_WAIT`] while the solver
    /// still fits its model (`unavailable`: a rig just started).
    async fn ask_solver<R: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        req: &impl serde::Serialize,
    ) -> anyhow::Result<R> {
        let deadline = tokio::time::Instant::now() + MODEL_WAIT;
        let mut said = false;
        loop {
            match query(&self.session, key, req, STEP_TIMEOUT).await {
                Err(e)
                    if e.reply().is_some_and(|r| r.error == ErrorKind::Unavailable)
                        && tokio::time::Instant::now() < deadline =>
                {
                    if !said {
                        eprintln!("waiting for the solver's model ({key}: {e})");
                        said = true;
                    }
                    tokio::time::sleep(Duration::from_millis(500)).await;
                }
                r => return Ok(r?),
            }
        }
    }
}

/// Why an experiment's step failed: the motion service's sentence, its
/// error kind, and whether the failure ends the whole run (stopped, or the
/// motion service or a service it waits for gone silent) rather than just
/// the point it happened at.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{detail}")]
pub struct StepError {
    pub detail: String,
    /// The motion service's error kind (none: it did not answer).
    pub kind: Option<ErrorKind>,
    pub ends_run: bool,
}

impl StepError {
    /// A failed `<ns>/motion/drive` query: stopped (`stopping`), a service
    /// it needs silent (`unavailable`), or no answer from the motion service
    /// itself end the run.
    pub fn from_query(e: &QueryError) -> StepError {
        match e.reply() {
            Some(r) => StepError {
                detail: r.detail.clone(),
                kind: Some(r.error),
                ends_run: r.error.ends_a_run(),
            },
            None => StepError {
                detail: e.to_string(),
                kind: None,
                ends_run: true,
            },
        }
    }

    /// The same failure, said with what was being done first.
    pub fn during(self, what: impl std::fmt::Display) -> StepError {
        StepError {
            detail: format!("{what}: {}", self.detail),
            ..self
        }
    }

    /// Whether the gateway or the bench refused the step (retrying will not help).
    pub fn refused(&self) -> bool {
        matches!(
            self.kind,
            Some(ErrorKind::Refused | ErrorKind::BenchRefused)
        )
    }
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
    let session = join(&a.service, cfg).await?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    crate::alive::require_alive(&session, &keys, "motion").await?;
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
    let corrections = r.steps.iter().skip(1).filter(|s| !s.back_to_best).count();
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
