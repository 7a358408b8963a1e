//! A client's handle on the rig's motion service (`paul-motion`,
//! `<ns>/motion/*`) and its solver: moves and paths, the drive step (vent,
//! set, commands, measure), the solver's predictions, and how a move is
//! steered. `paulctl move|path`, the lab's experiments and a lab's own Rust
//! program use it alike; it talks to the rig through the public keys only.

use std::time::Duration;

use crate::alive::AliveError;
use crate::msg::{
    DriveReply, DriveRequest, ErrorKind, FkReply, FkRequest, IkReply, IkRequest, JacobianSource,
    Method, MoveReport, MoveRequest, MoveTarget, PathReport, PathRequest, Pose, PoseSource,
    Steering, ValveCommand,
};
use crate::query::{query, QueryError};
use crate::runner::ServiceArgs;
use crate::session::Participant;
use crate::{Keys, LoadedConfig};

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

/// Why the handle could not join the rig, or a move, a path or a solver
/// query failed.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("joining the rig's zenoh network: {0}")]
    Join(String),
    #[error(transparent)]
    Missing(#[from] AliveError),
    #[error(transparent)]
    Query(#[from] QueryError),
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
pub async fn join_rig(
    service: &ServiceArgs,
    cfg: &LoadedConfig,
) -> Result<zenoh::Session, MotionError> {
    crate::session::open(cfg, Participant::Tool, &service.zenoh)
        .await
        .map_err(|e| MotionError::Join(e.to_string()))
}

impl Motion {
    /// Joins the rig and checks that the motion service, and what it needs,
    /// are there.
    pub async fn open(
        service: &ServiceArgs,
        cfg: &LoadedConfig,
        steer: &SteerArgs,
    ) -> Result<Self, MotionError> {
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
    ) -> Result<Self, MotionError> {
        let session = join_rig(service, cfg).await?;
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
    pub async fn move_to(&mut self, req: &MoveRequest) -> Result<MoveReport, MotionError> {
        let r: MoveReport = self
            .ask(&self.keys.motion_move(), req, MOVE_TIMEOUT)
            .await?;
        if let Some(s) = r.last() {
            self.current = s.times_ms.clone();
        }
        Ok(r)
    }

    /// A path through `<ns>/motion/path`.
    pub async fn path(&mut self, req: &PathRequest) -> Result<PathReport, MotionError> {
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
    ) -> Result<IkReply, MotionError> {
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
    pub async fn predict(&self, times: &[f64], method: Method) -> Result<FkReply, MotionError> {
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
    ) -> Result<R, MotionError> {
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
