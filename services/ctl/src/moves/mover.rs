//! The arm as a move sees it: the valve gateway, the solver's inverse
//! kinematics and the settled pose from the pose stream, over zenoh. A move
//! asks the solver for times, sets them through the gateway (the rig policy
//! applies there: one inflation at a time, the factors, the budget), waits
//! for the pose to settle, and, closed loop, corrects from the measured error.

use std::time::Duration;

use paul_common::geometry::{
    angle_between_deg, distance_mm, quat_from_euler_zyx_deg, quat_from_wxyz,
};
use paul_common::msg::{
    ErrorKind, FkReply, FkRequest, IkReply, IkRequest, Method, MoveEnd, MoveReport, MoveStep,
    MoveTarget, Pose, PoseSource, SettleParams, ValveCommand, ValveState, Vec3,
};
use paul_common::{Keys, LoadedConfig};
use paul_recorder::campaign::rig::{Abort, Rig};
use paul_recorder::settle::{default_params, Settled};
use tokio::sync::watch;

use super::correct::{Corrector, Local};
use super::held;
use crate::query::query;

/// How long the solver may take to answer one IK request.
const SOLVER_TIMEOUT: Duration = Duration::from_secs(20);
/// With an orientation target, mm one degree of error counts as (the solver's default).
const MM_PER_DEG: f64 = 1.0;
/// Finite-difference step of the model's Jacobian, ms.
const JACOBIAN_STEP_MS: f64 = 20.0;
/// How long a solver still fitting its model is waited for.
const MODEL_WAIT: Duration = Duration::from_secs(60);

/// How a move is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MoveOptions {
    /// Correct from the measured error after the open-loop step.
    pub closed_loop: bool,
    /// Closed loop stops within this distance of the target, mm.
    pub tol_mm: f64,
    /// Most correction steps after the open-loop one.
    pub max_corrections: usize,
    /// Vent to zero before the move (as the dataset was measured) instead
    /// of moving from the current state under the transition factor.
    pub from_zero: bool,
    pub method: Option<Method>,
    /// With an orientation target: mm one degree of error counts as.
    pub mm_per_deg: Option<f64>,
}

impl Default for MoveOptions {
    fn default() -> Self {
        Self {
            closed_loop: false,
            tol_mm: 1.0,
            max_corrections: 4,
            from_zero: true,
            method: None,
            mm_per_deg: None,
        }
    }
}

/// The rig, its solver, and the state the arm was last set to.
pub struct Mover {
    rig: Rig,
    /// Longest time a correction may ask for (`t_max_ms`, within the budget).
    t_max_ms: f64,
    settle: SettleParams,
    current: Vec<f64>,
}

/// A step that did not complete: the arm is left where it is.
fn stopped(a: Abort) -> String {
    match a {
        Abort::Stopped => "interrupted (Ctrl-C): the arm is left where it is".into(),
        Abort::GaveUp(what) => format!("no answer from {what}: the arm is left where it is"),
        Abort::Refused(why) => format!("the gateway refused: {why}"),
        Abort::Link(why) => format!("the bench link failed ({why}): the arm is left where it is"),
    }
}

fn pose_of(s: &Settled) -> Pose {
    Pose {
        position_mm: s.position_mm,
        quaternion_wxyz: s.quaternion_wxyz,
        euler_zyx_deg: s.euler_zyx_deg,
    }
}

impl Mover {
    /// Joins the rig: poses from `pose_source`; a stream or service absent
    /// for `wait` stops the move that waits for it.
    pub async fn open(
        session: zenoh::Session,
        cfg: &LoadedConfig,
        pose_source: PoseSource,
        wait: Duration,
        stop: watch::Receiver<bool>,
    ) -> anyhow::Result<Self> {
        let keys = Keys::new(cfg.rig.rig.namespace.clone());
        let (waiting, _) = watch::channel(None);
        let rig = Rig::open(
            session,
            keys,
            pose_source,
            cfg.rig.rig.time_scale,
            wait,
            stop,
            waiting,
        )
        .await
        .map_err(|e| anyhow::anyhow!("subscribing to the pose stream: {e}"))?;
        let mut mover = Self {
            rig,
            t_max_ms: cfg.rig.rig.t_max_ms.min(cfg.rig.safety.budget_ms),
            settle: default_params(),
            current: vec![0.0; cfg.rig.arm.channels()],
        };
        mover.current = mover.read_times().await?;
        Ok(mover)
    }

    /// The times the gateway says the arm is at (what a `set` moves from).
    async fn read_times(&self) -> anyhow::Result<Vec<f64>> {
        let key = self.rig.keys.valves_state();
        let sub = self
            .rig
            .session
            .declare_subscriber(&key)
            .await
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        let deadline = tokio::time::Instant::now() + self.rig.wait;
        loop {
            let got = tokio::time::timeout_at(deadline, sub.recv_async()).await;
            let Ok(Ok(sample)) = got else {
                anyhow::bail!("no valve state on {key} (is paul-valves running?)");
            };
            if let Ok(v) = serde_json::from_slice::<ValveState>(&sample.payload().to_bytes()) {
                if v.times_ms.len() == self.current.len() {
                    return Ok(v.times_ms);
                }
            }
        }
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.rig.session
    }

    pub fn keys(&self) -> &Keys {
        &self.rig.keys
    }

    /// The times the arm was last set to, ms.
    pub fn current(&self) -> &[f64] {
        &self.current
    }

    /// Sends one raw valve command (the gateway's policy applies).
    pub async fn command(&mut self, cmd: &ValveCommand) -> Result<(), String> {
        self.rig.command(cmd).await.map(|_| ()).map_err(stopped)
    }

    /// Vents to zero: every exhaust open until the gateway's estimate of
    /// every bladder is empty. A move from zero starts from there at once:
    /// where the arm settles depends on the air it holds, not on its swing.
    pub async fn empty(&mut self) -> Result<(), String> {
        self.rig.vent_empty().await.map_err(stopped)?;
        self.current.iter_mut().for_each(|t| *t = 0.0);
        Ok(())
    }

    /// Vents to zero and measures the settled rest pose.
    pub async fn vent(&mut self) -> Result<Pose, String> {
        self.empty().await?;
        self.measure().await
    }

    /// The settled pose from now on (one retry when the first window does not settle).
    pub async fn measure(&mut self) -> Result<Pose, String> {
        Ok(pose_of(&self.settled().await?))
    }

    async fn settled(&mut self) -> Result<Settled, String> {
        let mut why = String::new();
        for _ in 0..2 {
            match self.rig.settle(self.settle, paul_common::now_ns()).await {
                Ok(Ok(s)) => return Ok(s),
                Ok(Err(u)) => why = u.to_string(),
                Err(a) => return Err(stopped(a)),
            }
        }
        Err(format!("the pose did not settle: {why}"))
    }

    /// Sets `times` from the current state and measures the settled pose;
    /// an error when the bench did not hold them while the pose settled.
    pub async fn drive(&mut self, times: &[f64]) -> Result<(Pose, u64), String> {
        self.set(times).await.map_err(stopped)?;
        let s = self.settled().await?;
        // The gateway's own times after the set (it may round what was asked).
        self.held(Some(&self.current)).await?;
        Ok((pose_of(&s), s.stamp_ns))
    }

    /// An error saying why, when the bench latched a fault (and vented) or
    /// the gateway is at other times than `expect`; `Ok` also when no state
    /// comes within 2 s (the next command finds out).
    pub async fn held(&self, expect: Option<&[f64]>) -> Result<(), String> {
        let key = self.rig.keys.valves_state();
        let Ok(sub) = self.rig.session.declare_subscriber(&key).await else {
            return Ok(());
        };
        let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
        while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
            if let Ok(v) = serde_json::from_slice::<ValveState>(&sample.payload().to_bytes()) {
                return match held::state_trouble(&v, expect) {
                    Some(why) => Err(why),
                    None => Ok(()),
                };
            }
        }
        Ok(())
    }

    /// Sets `times` from the current state; when the policy refuses the
    /// transition (its factor would put a bladder past the budget), through
    /// zero instead. Then the settled pose.
    async fn drive_or_through_zero(&mut self, times: &[f64]) -> Result<(Pose, u64), String> {
        if let Err(a) = self.set(times).await {
            if !matches!(a, Abort::Refused(_)) {
                return Err(stopped(a));
            }
            tracing::info!("{}; going through zero", stopped(a));
            self.empty().await?;
            self.set(times).await.map_err(stopped)?;
        }
        let s = self.settled().await?;
        // The gateway's own times after the set (it may round what was asked).
        self.held(Some(&self.current)).await?;
        Ok((pose_of(&s), s.stamp_ns))
    }

    async fn set(&mut self, times: &[f64]) -> Result<(), Abort> {
        let reply = self
            .rig
            .command(&ValveCommand::Set {
                times_ms: times.to_vec(),
            })
            .await?;
        self.current = if reply.state.times_ms.len() == times.len() {
            reply.state.times_ms
        } else {
            times.to_vec()
        };
        Ok(())
    }

    /// Asks the solver for times reaching `aim` with the target's
    /// orientation; of several solutions, the one nearest `near` (when given).
    pub async fn solve(
        &self,
        target: &MoveTarget,
        aim: Vec3,
        near: Option<&[f64]>,
        opts: &MoveOptions,
    ) -> anyhow::Result<IkReply> {
        let req = IkRequest {
            position_mm: aim,
            quaternion_wxyz: None,
            euler_zyx_deg: target.euler_zyx_deg,
            current_times_ms: near.map(<[f64]>::to_vec),
            method: opts.method,
            mm_per_deg: opts.mm_per_deg,
        };
        self.ask(&self.rig.keys.solver_ik(), &req).await
    }

    /// One query to the solver; while its model is still being fitted
    /// (`unavailable`), asked again for up to [`MODEL_WAIT`].
    async fn ask<R: serde::de::DeserializeOwned>(
        &self,
        key: &str,
        req: &impl serde::Serialize,
    ) -> anyhow::Result<R> {
        let started = std::time::Instant::now();
        loop {
            match query(&self.rig.session, key, req, SOLVER_TIMEOUT).await {
                Err(e)
                    if e.reply().is_some_and(|r| r.error == ErrorKind::Unavailable)
                        && started.elapsed() < MODEL_WAIT =>
                {
                    tracing::info!("waiting for the solver: {e}");
                    tokio::time::sleep(Duration::from_millis(500)).await;
                }
                r => return Ok(r?),
            }
        }
    }

    /// The solver's forward prediction for `times`.
    pub async fn predict(&self, times: &[f64], method: Method) -> anyhow::Result<FkReply> {
        let req = FkRequest {
            times_ms: times.to_vec(),
            method: Some(method),
            jacobian: false,
        };
        self.ask(&self.rig.keys.solver_fk(), &req).await
    }

    /// One move: inverse kinematics, set, settle, measure; closed loop, then
    /// corrections until the tolerance, no improvement or the step limit,
    /// each from zero, along the model's local Jacobian ([`Corrector`]). An
    /// unreachable target is reported with the nearest reachable pose and
    /// nothing is driven. Fails only when the solver cannot be asked at first.
    pub async fn move_to(
        &mut self,
        target: MoveTarget,
        opts: &MoveOptions,
    ) -> anyhow::Result<MoveReport> {
        let ik = self
            .solve(
                &target,
                target.position_mm,
                (!opts.from_zero).then_some(self.current.as_slice()),
                opts,
            )
            .await?;
        let mut report = MoveReport {
            target,
            predicted: ik.predicted,
            predicted_error_mm: ik.predicted_error_mm,
            reachable: ik.reachable,
            steps: Vec::new(),
            end: MoveEnd::OpenLoop,
        };
        if !ik.reachable {
            report.end = MoveEnd::Unreachable;
            return Ok(report);
        }
        if opts.from_zero {
            if let Err(why) = self.empty().await {
                report.end = MoveEnd::Stopped(why);
                return Ok(report);
            }
        }
        let mut corrector = Corrector::new(target.position_mm, opts.tol_mm, opts.max_corrections);
        if let Some(e) = target.euler_zyx_deg {
            corrector = corrector.holding(
                quat_from_euler_zyx_deg(e),
                opts.mm_per_deg.unwrap_or(MM_PER_DEG),
            );
        }
        let mut times = ik.times_ms;
        loop {
            let (reached, stamp_ns) = match self.drive_or_through_zero(&times).await {
                Ok(r) => r,
                Err(why) => {
                    report.end = MoveEnd::Stopped(why);
                    return Ok(report);
                }
            };
            report
                .steps
                .push(step(&target, times.clone(), reached, stamp_ns));
            if !opts.closed_loop {
                return Ok(report);
            }
            if let Some(end) = corrector.decide(reached.position_mm) {
                report.end = end;
                return Ok(report);
            }
            let local = match self.local(&times).await {
                Ok(l) if !l.channels.is_empty() => l,
                Ok(_) => {
                    report.end = MoveEnd::NoImprovement;
                    return Ok(report);
                }
                Err(e) => {
                    report.end = MoveEnd::Stopped(format!("the solver failed: {e:#}"));
                    return Ok(report);
                }
            };
            times = corrector.next_times(reached.position_mm, &local, self.t_max_ms);
            // Each correction starts from zero, as the dataset's samples did:
            // a small transition from here is mostly lost to the valves'
            // opening and the silicone's play, so the arm would hardly move.
            if let Err(why) = self.empty().await {
                report.end = MoveEnd::Stopped(why);
                return Ok(report);
            }
        }
    }

    /// The forward model around `times`: its tip and its Jacobian over the
    /// inflated channels (finite differences of [`JACOBIAN_STEP_MS`]).
    async fn local(&self, times: &[f64]) -> anyhow::Result<Local> {
        let model = self.predict(times, Method::Default).await?;
        let model_rotation = quat_from_wxyz(model.quaternion_wxyz);
        let channels: Vec<usize> = (0..times.len()).filter(|&c| times[c] >= 0.5).collect();
        let (mut jacobian, mut rotation_jacobian) = (Vec::new(), Vec::new());
        for &c in &channels {
            let h = if times[c] + JACOBIAN_STEP_MS <= self.t_max_ms {
                JACOBIAN_STEP_MS
            } else {
                -JACOBIAN_STEP_MS
            };
            let mut t = times.to_vec();
            t[c] += h;
            let p = self.predict(&t, Method::Default).await?;
            jacobian.push(std::array::from_fn(|i| {
                (p.position_mm[i] - model.position_mm[i]) / h
            }));
            let turn = (quat_from_wxyz(p.quaternion_wxyz) * model_rotation.inverse()).scaled_axis();
            rotation_jacobian.push(std::array::from_fn(|i| turn[i].to_degrees() / h));
        }
        Ok(Local {
            times_ms: times.to_vec(),
            model_mm: model.position_mm,
            jacobian,
            model_rotation,
            rotation_jacobian,
            channels,
        })
    }
}

/// A measured step against its target.
pub fn step(target: &MoveTarget, times_ms: Vec<f64>, reached: Pose, stamp_ns: u64) -> MoveStep {
    MoveStep {
        times_ms,
        error_mm: distance_mm(reached.position_mm, target.position_mm),
        error_deg: target.euler_zyx_deg.map(|e| {
            angle_between_deg(
                &quat_from_euler_zyx_deg(e),
                &quat_from_wxyz(reached.quaternion_wxyz),
            )
        }),
        reached,
        stamp_ns,
    }
}
