//! The arm as a move sees it: the valve gateway, the solver's inverse
//! kinematics and the settled pose from the pose stream, over zenoh. A move
//! asks the solver for times, sets them through the gateway (the rig policy
//! applies there: one inflation at a time, the factors, the budget), waits
//! for the pose to settle, and, closed loop, corrects from the measured
//! error along the model's Jacobian (analytic from the solver, or finite
//! differences). Every measured step goes to the job's progress sink.

use std::time::Duration;

use paul_common::geometry::{
    angle_between_deg, distance_mm, quat_from_euler_zyx_deg, quat_from_wxyz,
};
use paul_common::msg::{
    ErrorKind, FkReply, FkRequest, IkReply, IkRequest, JacobianSource, Method, MoveEnd, MoveReport,
    MoveStep, MoveTarget, Pose, PoseSource, SettleParams, Steering, StepKind, ValveCommand,
    ValveState, Vec3,
};
use paul_common::query::query;
use paul_common::{Keys, LoadedConfig};
use paul_rig::held;
use paul_rig::settle::{default_params, Settled};
use paul_rig::{Abort, Rig};
use tokio::sync::{mpsc, watch};

use crate::correct::{Corrector, Local};

/// How long the solver may take to answer one query.
const SOLVER_TIMEOUT: Duration = Duration::from_secs(20);
/// With an orientation target, mm one degree of error counts as (the solver's default).
const MM_PER_DEG: f64 = 1.0;
/// Finite-difference step of the model's Jacobian, ms.
const JACOBIAN_STEP_MS: f64 = 20.0;
/// Most steps back to the best step's times at the end of a closed loop.
/// Each lands anew, scattered by the rig's repeatability; with two, 2 of 40
/// moves through the cameras (one run, time scale 1) still ended worse
/// than their open-loop step.
const BACK_TRIES: usize = 4;
/// How long a solver still fitting its model is waited for.
const MODEL_WAIT: Duration = Duration::from_secs(60);

/// One measured step, for the progress stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StepEvent {
    pub target: MoveTarget,
    /// From 0 (the open-loop step).
    pub index: usize,
    pub kind: StepKind,
    /// Where these times were expected to land, mm.
    pub predicted_mm: Vec3,
    pub step: MoveStep,
}

/// The rig, its solver, and the state the arm was last set to.
pub struct Mover {
    rig: Rig,
    /// Longest time a correction may ask for (`t_max_ms`, within the budget).
    t_max_ms: f64,
    settle: SettleParams,
    current: Vec<f64>,
    steps: Option<mpsc::UnboundedSender<StepEvent>>,
    /// Solver queries made, for the figures of the analytic Jacobian.
    pub solver_queries: usize,
}

/// A step that did not complete: the arm is left where it is.
pub fn stopped(a: Abort) -> String {
    match a {
        Abort::Stopped => "stopped (<ns>/motion/stop): the arm is left where it is".into(),
        Abort::GaveUp(what) => format!("no answer from {what}: the arm is left where it is"),
        Abort::Refused(why) => format!("the gateway refused: {why}"),
        Abort::Link(why) => format!("the bench link failed ({why}): the arm is left where it is"),
    }
}

/// Why a drive failed, as the error kind a client can act on.
#[derive(Debug, Clone, PartialEq)]
pub struct Failed {
    pub kind: ErrorKind,
    pub detail: String,
}

impl Failed {
    fn from_abort(a: Abort) -> Self {
        let kind = match &a {
            Abort::Stopped => ErrorKind::Stopping,
            Abort::GaveUp(_) => ErrorKind::Unavailable,
            Abort::Refused(_) => ErrorKind::Refused,
            Abort::Link(_) => ErrorKind::Link,
        };
        Self {
            kind,
            detail: stopped(a),
        }
    }

    fn unsettled(detail: String) -> Self {
        Self {
            kind: ErrorKind::Timeout,
            detail,
        }
    }

    fn not_held(detail: String) -> Self {
        Self {
            kind: ErrorKind::Vented,
            detail,
        }
    }
}

impl std::fmt::Display for Failed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.detail)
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
    /// Joins the rig: poses from `pose_source`, valve commands sent as
    /// `holder`; a stream or service absent for `wait` stops the move that
    /// waits for it, and `stop` turning true stops it at once.
    pub async fn open(
        session: zenoh::Session,
        cfg: &LoadedConfig,
        pose_source: PoseSource,
        wait: Duration,
        stop: watch::Receiver<bool>,
        holder: Option<String>,
    ) -> Result<Self, Failed> {
        let keys = Keys::new(cfg.rig.rig.namespace.clone());
        let (waiting, _) = watch::channel(None);
        let mut rig = Rig::open(
            session,
            keys,
            pose_source,
            cfg.rig.rig.time_scale,
            wait,
            stop,
            waiting,
        )
        .await
        .map_err(|e| Failed {
            kind: ErrorKind::Internal,
            detail: format!("subscribing to the pose stream: {e}"),
        })?;
        rig.holder = holder;
        let mut mover = Self {
            rig,
            t_max_ms: cfg.rig.rig.t_max_ms.min(cfg.rig.safety.budget_ms),
            settle: default_params(),
            current: vec![0.0; cfg.rig.arm.channels()],
            steps: None,
            solver_queries: 0,
        };
        mover.current = mover.read_times().await?;
        Ok(mover)
    }

    /// Every measured step goes to `sink` from now on.
    pub fn report_steps(&mut self, sink: mpsc::UnboundedSender<StepEvent>) {
        self.steps = Some(sink);
    }

    /// The times the gateway says the arm is at (what a `set` moves from).
    async fn read_times(&self) -> Result<Vec<f64>, Failed> {
        let key = self.rig.keys.valves_state();
        let absent = || Failed {
            kind: ErrorKind::Unavailable,
            detail: format!("no valve state on {key} (is paul-valves running?)"),
        };
        let sub = self
            .rig
            .session
            .declare_subscriber(&key)
            .await
            .map_err(|_| absent())?;
        let deadline = tokio::time::Instant::now() + self.rig.wait;
        loop {
            let got = tokio::time::timeout_at(deadline, sub.recv_async()).await;
            let Ok(Ok(sample)) = got else {
                return Err(absent());
            };
            if let Ok(v) = serde_json::from_slice::<ValveState>(&sample.payload().to_bytes()) {
                if v.times_ms.len() == self.current.len() {
                    return Ok(v.times_ms);
                }
            }
        }
    }

    /// The times the arm was last set to, ms.
    pub fn current(&self) -> &[f64] {
        &self.current
    }

    /// Sends one raw valve command (the gateway's policy applies).
    pub async fn command(&mut self, cmd: &ValveCommand) -> Result<(), Failed> {
        let reply = self.rig.command(cmd).await.map_err(Failed::from_abort)?;
        if reply.state.times_ms.len() == self.current.len() {
            self.current = reply.state.times_ms;
        }
        Ok(())
    }

    /// Vents to zero: every exhaust open until the gateway's estimate of
    /// every bladder is empty. A move from zero starts from there at once:
    /// where the arm settles depends on the air it holds, not on its swing.
    pub async fn empty(&mut self) -> Result<(), Failed> {
        self.rig.vent_empty().await.map_err(Failed::from_abort)?;
        self.current.iter_mut().for_each(|t| *t = 0.0);
        Ok(())
    }

    /// The settled pose from now on (one retry when the first window does
    /// not settle), and the mean stamp of its window.
    pub async fn measure(&mut self) -> Result<(Pose, u64), Failed> {
        let mut why = String::new();
        for _ in 0..2 {
            match self.rig.settle(self.settle, paul_common::now_ns()).await {
                Ok(Ok(s)) => return Ok((pose_of(&s), s.stamp_ns)),
                Ok(Err(u)) => why = u.to_string(),
                Err(a) => return Err(Failed::from_abort(a)),
            }
        }
        Err(Failed::unsettled(format!("the pose did not settle: {why}")))
    }

    /// An error saying why, when the bench latched a fault (and vented) or
    /// the gateway is at other times than `expect`; `Ok` also when no state
    /// comes within 2 s (the next command finds out).
    pub async fn held(&self, expect: Option<&[f64]>) -> Result<(), Failed> {
        let key = self.rig.keys.valves_state();
        let Ok(sub) = self.rig.session.declare_subscriber(&key).await else {
            return Ok(());
        };
        let deadline = tokio::time::Instant::now() + Duration::from_secs(2);
        while let Ok(Ok(sample)) = tokio::time::timeout_at(deadline, sub.recv_async()).await {
            if let Ok(v) = serde_json::from_slice::<ValveState>(&sample.payload().to_bytes()) {
                return match held::state_trouble(&v, expect) {
                    Some(why) => Err(Failed::not_held(why)),
                    None => Ok(()),
                };
            }
        }
        Ok(())
    }

    /// Sets `times` from the current state and measures the settled pose;
    /// an error when the bench did not hold them while the pose settled.
    pub async fn drive(&mut self, times: &[f64]) -> Result<(Pose, u64), Failed> {
        self.set(times).await.map_err(Failed::from_abort)?;
        self.settled_and_held().await
    }

    async fn settled_and_held(&mut self) -> Result<(Pose, u64), Failed> {
        let measured = self.measure().await?;
        // The gateway's own times after the set (it may round what was asked).
        self.held(Some(&self.current)).await?;
        Ok(measured)
    }

    /// Sets `times` from the current state; when the policy refuses the
    /// transition (its factor would put a bladder past the budget), through
    /// zero instead. Then the settled pose.
    async fn drive_or_through_zero(&mut self, times: &[f64]) -> Result<(Pose, u64), Failed> {
        if let Err(a) = self.set(times).await {
            if !matches!(a, Abort::Refused(_)) {
                return Err(Failed::from_abort(a));
            }
            tracing::info!("{}; going through zero", stopped(a));
            self.empty().await?;
            self.set(times).await.map_err(Failed::from_abort)?;
        }
        self.settled_and_held().await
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

    /// Asks the solver for times reaching `target`; of several solutions,
    /// the one nearest `near` (when given).
    pub async fn solve(
        &mut self,
        target: &MoveTarget,
        near: Option<&[f64]>,
        steer: &Steering,
    ) -> Result<IkReply, Failed> {
        let req = IkRequest {
            position_mm: target.position_mm,
            quaternion_wxyz: None,
            euler_zyx_deg: target.euler_zyx_deg,
            current_times_ms: near.map(<[f64]>::to_vec),
            method: steer.method,
            mm_per_deg: steer.mm_per_deg,
        };
        let key = self.rig.keys.solver_ik();
        self.ask(&key, &req).await
    }

    /// One query to the solver; while its model is still being fitted
    /// (`unavailable`), asked again for up to [`MODEL_WAIT`].
    async fn ask<R: serde::de::DeserializeOwned>(
        &mut self,
        key: &str,
        req: &impl serde::Serialize,
    ) -> Result<R, Failed> {
        let started = std::time::Instant::now();
        loop {
            self.solver_queries += 1;
            match query(&self.rig.session, key, req, SOLVER_TIMEOUT).await {
                Ok(r) => return Ok(r),
                Err(e)
                    if e.reply().is_some_and(|r| r.error == ErrorKind::Unavailable)
                        && started.elapsed() < MODEL_WAIT =>
                {
                    tracing::info!("waiting for the solver: {e}");
                    tokio::time::sleep(Duration::from_millis(500)).await;
                }
                Err(e) => {
                    let kind = match e.reply() {
                        Some(r) => r.error,
                        None => ErrorKind::Unavailable,
                    };
                    return Err(Failed {
                        kind,
                        detail: format!("the solver failed: {e}"),
                    });
                }
            }
        }
    }

    /// The solver's forward prediction for `times`, with its Jacobian when asked.
    async fn predict(
        &mut self,
        times: &[f64],
        method: Method,
        jacobian: bool,
    ) -> Result<FkReply, Failed> {
        let req = FkRequest {
            times_ms: times.to_vec(),
            method: Some(method),
            jacobian,
        };
        let key = self.rig.keys.solver_fk();
        self.ask(&key, &req).await
    }

    /// One move: inverse kinematics, set, settle, measure; closed loop, then
    /// corrections until the tolerance, no improvement or the step limit,
    /// each from zero, along the model's local Jacobian ([`Corrector`]); a
    /// loop that ended worse than its best step goes back to that step's
    /// times. An unreachable target is reported with the nearest reachable
    /// pose and nothing is driven. Fails only when the solver cannot be
    /// asked at first.
    pub async fn move_to(
        &mut self,
        target: MoveTarget,
        steer: &Steering,
        from_zero: bool,
    ) -> Result<MoveReport, Failed> {
        let near = (!from_zero).then(|| self.current.clone());
        let ik = self.solve(&target, near.as_deref(), steer).await?;
        let mut report = MoveReport {
            target,
            predicted: ik.predicted,
            predicted_error_mm: ik.predicted_error_mm,
            reachable: ik.reachable,
            steps: Vec::new(),
            end: MoveEnd::OpenLoop,
            stopped_by: None,
        };
        if !ik.reachable {
            report.end = MoveEnd::Unreachable;
            return Ok(report);
        }
        if from_zero {
            if let Err(why) = self.empty().await {
                report.stopped_by = Some(why.kind);
                report.end = MoveEnd::Stopped(why.detail);
                return Ok(report);
            }
        }
        let mut corrector = Corrector::new(target.position_mm, steer.tol_mm, steer.max_steps);
        if let Some(e) = target.euler_zyx_deg {
            corrector = corrector.holding(
                quat_from_euler_zyx_deg(e),
                steer.mm_per_deg.unwrap_or(MM_PER_DEG),
            );
        }
        let mut times = ik.times_ms;
        let mut expected = ik.predicted.position_mm;
        loop {
            let kind = if report.steps.is_empty() {
                StepKind::OpenLoop
            } else {
                StepKind::Correction
            };
            if let Err(why) = self.step(&mut report, &times, kind, expected).await {
                report.stopped_by = Some(why.kind);
                report.end = MoveEnd::Stopped(why.detail);
                return Ok(report);
            }
            if !steer.closed_loop {
                return Ok(report);
            }
            let reached = report.steps[report.steps.len() - 1].reached.position_mm;
            if let Some(end) = corrector.decide(reached) {
                report.end = end;
                break;
            }
            let local = match self.local(&times, steer.jacobian).await {
                Ok(l) if !l.channels.is_empty() => l,
                Ok(_) => {
                    report.end = MoveEnd::NoImprovement;
                    break;
                }
                Err(e) => {
                    report.stopped_by = Some(e.kind);
                    report.end = MoveEnd::Stopped(e.detail);
                    return Ok(report);
                }
            };
            // A first step from here landed where the transition put it:
            // the corrections, from zero, learn nothing of the bias from it.
            let from_here = !from_zero && report.steps.len() == 1;
            let landed = (!from_here).then_some(reached);
            times = corrector.next_times(landed, &local, self.t_max_ms);
            expected = corrector.expected(&local);
            // Each correction starts from zero, as the dataset's samples did:
            // a small transition from here is mostly lost to the valves'
            // opening and the silicone's play, so the arm would hardly move.
            if let Err(why) = self.empty().await {
                report.stopped_by = Some(why.kind);
                report.end = MoveEnd::Stopped(why.detail);
                return Ok(report);
            }
        }
        // Ended worse than its best step: back to that step's times, again
        // (at most BACK_TRIES times) while the landing is worse than the
        // open-loop step's (a landing scatters by the rig's repeatability).
        let open_mm = report.steps[0].error_mm;
        for _ in 0..BACK_TRIES {
            let Some(best) = corrector.back_to_best() else {
                break;
            };
            let best = report.steps[best].clone();
            let back = match self.empty().await {
                Ok(()) => {
                    self.step(
                        &mut report,
                        &best.times_ms,
                        StepKind::BackToBest,
                        best.reached.position_mm,
                    )
                    .await
                }
                Err(e) => Err(e),
            };
            if let Err(why) = back {
                report.stopped_by = Some(why.kind);
                report.end = MoveEnd::Stopped(why.detail);
                break;
            }
            let landed = report.steps[report.steps.len() - 1].reached.position_mm;
            if corrector.record(landed) <= open_mm {
                break;
            }
        }
        Ok(report)
    }

    /// Drives `times` (through zero when the transition is refused),
    /// measures, records the step in `report` and hands it to the sink.
    async fn step(
        &mut self,
        report: &mut MoveReport,
        times: &[f64],
        kind: StepKind,
        predicted_mm: Vec3,
    ) -> Result<(), Failed> {
        let (reached, stamp_ns) = self.drive_or_through_zero(times).await?;
        let mut s = step(&report.target, times.to_vec(), reached, stamp_ns);
        s.back_to_best = kind == StepKind::BackToBest;
        if let Some(sink) = &self.steps {
            let _ = sink.send(StepEvent {
                target: report.target,
                index: report.steps.len(),
                kind,
                predicted_mm,
                step: s.clone(),
            });
        }
        report.steps.push(s);
        Ok(())
    }

    /// The forward model around `times`: its tip and its Jacobian over the
    /// inflated channels, analytic from the solver (one query) or by finite
    /// differences of [`JACOBIAN_STEP_MS`] (one query per channel more).
    async fn local(&mut self, times: &[f64], how: JacobianSource) -> Result<Local, Failed> {
        let analytic = how == JacobianSource::Analytic;
        let model = self.predict(times, Method::Default, analytic).await?;
        let model_rotation = quat_from_wxyz(model.quaternion_wxyz);
        let channels: Vec<usize> = (0..times.len()).filter(|&c| times[c] >= 0.5).collect();
        let (mut jacobian, mut rotation_jacobian) = (Vec::new(), Vec::new());
        if analytic {
            let j = model.jacobian.as_ref().ok_or_else(|| Failed {
                kind: ErrorKind::Internal,
                detail: "the solver answered no Jacobian (an older paul-solver?)".into(),
            })?;
            for &c in &channels {
                jacobian.push(j.position_mm_per_ms[c]);
                rotation_jacobian.push(j.rotation_deg_per_ms[c]);
            }
        } else {
            for &c in &channels {
                let h = if times[c] + JACOBIAN_STEP_MS <= self.t_max_ms {
                    JACOBIAN_STEP_MS
                } else {
                    -JACOBIAN_STEP_MS
                };
                let mut t = times.to_vec();
                t[c] += h;
                let p = self.predict(&t, Method::Default, false).await?;
                jacobian.push(std::array::from_fn(|i| {
                    (p.position_mm[i] - model.position_mm[i]) / h
                }));
                let turn =
                    (quat_from_wxyz(p.quaternion_wxyz) * model_rotation.inverse()).scaled_axis();
                rotation_jacobian.push(std::array::from_fn(|i| turn[i].to_degrees() / h));
            }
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
        back_to_best: false,
    }
}
