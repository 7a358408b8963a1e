//! The zenoh side: `<ns>/motion/move`, `<ns>/motion/path` and
//! `<ns>/motion/drive` (queryables: one job at a time, each under the valve
//! gateway's hold, so nothing else drives the valves meanwhile),
//! `<ns>/motion/stop` (subscriber: ends the running job), every measured
//! step on `<ns>/motion/progress`, and `<ns>/motion/info`. A request never
//! stops the service; every failure is a `reply_err` naming what to do.

use std::future::Future;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use paul_common::geometry::show3;
use paul_common::msg::{
    DriveReply, DriveRequest, ErrorKind, ErrorReply, JobSummary, MoveEnd, MoveProgress, MoveReport,
    MoveRequest, PathReport, PathRequest, PoseSource, ServiceInfo, Steering, ValveCommand,
};
use paul_common::query::{parse_request, reply};
use paul_common::{Keys, LoadedConfig};
use paul_rig::hold::Hold;
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use zenoh::bytes::Encoding;

use crate::jobs::{Jobs, Started};
use crate::mover::{Failed, Mover, StepEvent};
use crate::path;

/// Why the service could not run.
#[derive(Debug, thiserror::Error)]
pub enum MotionError {
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// What the service shares with its jobs.
struct Shared {
    config: LoadedConfig,
    session: zenoh::Session,
    keys: Keys,
    service: ServiceInfo,
    jobs: Mutex<Jobs>,
}

/// Runs the motion service until `shutdown` resolves; a job still running
/// is stopped (the arm left where it is) and answered first.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    service: ServiceInfo,
    shutdown: impl Future<Output = ()>,
) -> Result<(), MotionError> {
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let zerr = |e: zenoh::Error| MotionError::Zenoh(e.to_string());
    let moves = session
        .declare_queryable(keys.motion_move())
        .await
        .map_err(zerr)?;
    let paths = session
        .declare_queryable(keys.motion_path())
        .await
        .map_err(zerr)?;
    let drives = session
        .declare_queryable(keys.motion_drive())
        .await
        .map_err(zerr)?;
    let info = session
        .declare_queryable(keys.service_info("motion"))
        .await
        .map_err(zerr)?;
    let stop = session
        .declare_subscriber(keys.motion_stop())
        .await
        .map_err(zerr)?;
    let shared = Arc::new(Shared {
        config,
        session: session.clone(),
        keys,
        service,
        jobs: Mutex::new(Jobs::default()),
    });
    let mut pending = JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = moves.recv_async() => {
                let Ok(q) = q else { break };
                pending.spawn(answer_move(shared.clone(), q));
            }
            q = paths.recv_async() => {
                let Ok(q) = q else { break };
                pending.spawn(answer_path(shared.clone(), q));
            }
            q = drives.recv_async() => {
                let Ok(q) = q else { break };
                pending.spawn(answer_drive(shared.clone(), q));
            }
            q = info.recv_async() => {
                let Ok(q) = q else { break };
                let answer = lock(&shared.jobs).info(&shared.service);
                reply(&q, Ok(answer)).await;
            }
            s = stop.recv_async() => {
                if s.is_err() {
                    break;
                }
                match lock(&shared.jobs).stop() {
                    Some(job) => tracing::warn!("stop asked: ending {job}"),
                    None => tracing::info!("stop asked with nothing running"),
                }
            }
            Some(_) = pending.join_next(), if !pending.is_empty() => {}
        }
    }
    lock(&shared.jobs).stop();
    while pending.join_next().await.is_some() {}
    Ok(())
}

fn lock(jobs: &Mutex<Jobs>) -> std::sync::MutexGuard<'_, Jobs> {
    jobs.lock().unwrap_or_else(|p| p.into_inner())
}

fn refused(f: Failed) -> ErrorReply {
    ErrorReply::new(f.kind, f.detail)
}

/// A job from start to end: the service's one job slot, the valves' hold,
/// a mover on the rig, the progress stream; always answered.
struct Job {
    shared: Arc<Shared>,
    started: Started,
    hold: Hold,
    point: Arc<AtomicUsize>,
    points: Option<usize>,
    what: String,
}

impl Job {
    /// Takes the job slot and the valves' hold; `busy` when either is taken.
    async fn begin(
        shared: &Arc<Shared>,
        kind: &str,
        what: String,
        points: Option<usize>,
    ) -> Result<Self, ErrorReply> {
        let started = lock(&shared.jobs)
            .start(kind, what.clone())
            .map_err(|busy| ErrorReply::new(ErrorKind::Busy, busy))?;
        let holder = format!("motion {}", shared.service.instance);
        let hold = Hold::take(
            &shared.session,
            &shared.keys,
            &holder,
            &format!("{}: {what}", started.job),
        )
        .await;
        let hold = match hold {
            Ok(h) => h,
            Err(e) => {
                let err = ErrorReply::new(e.kind(), e.to_string());
                lock(&shared.jobs).finish(JobSummary {
                    job: started.job.clone(),
                    what,
                    end: format!("not started: {}", err.detail),
                    steps: 0,
                    error_mm: None,
                    seconds: 0.0,
                });
                return Err(err);
            }
        };
        Ok(Self {
            shared: shared.clone(),
            started,
            hold,
            point: Arc::new(AtomicUsize::new(0)),
            points,
            what,
        })
    }

    /// A mover for this job, its steps published on `<ns>/motion/progress`;
    /// the beacon lit when poses come from the cameras.
    async fn mover(&self, source: PoseSource, wait_s: f64) -> Result<Mover, Failed> {
        let mut mover = Mover::open(
            self.shared.session.clone(),
            &self.shared.config,
            source,
            Duration::from_secs_f64(wait_s),
            self.started.stop.clone(),
            Some(self.hold.holder().to_string()),
        )
        .await?;
        let (tx, rx) = mpsc::unbounded_channel();
        mover.report_steps(tx);
        tokio::spawn(publish_steps(
            self.shared.clone(),
            rx,
            self.started.job.clone(),
            self.point.clone(),
            self.points,
            self.started.started,
        ));
        if source == PoseSource::Beacon {
            // The cameras see the beacon only when its LEDs are lit.
            mover.command(&ValveCommand::Led { rgb: [255; 3] }).await?;
        }
        Ok(mover)
    }

    /// Ends the job with `result`: how it ended (from `summary`: the end,
    /// the steps measured, the last error) recorded, the hold released; the
    /// answer to send.
    async fn conclude<T>(
        self,
        result: Result<T, Failed>,
        summary: impl FnOnce(&T) -> (String, usize, Option<f64>),
    ) -> Result<T, ErrorReply> {
        let (end, steps, error_mm) = match &result {
            Ok(r) => summary(r),
            Err(f) => (format!("failed: {}", f.detail), 0, None),
        };
        self.end(end, steps, error_mm).await;
        result.map_err(refused)
    }

    /// Releases the hold and records how the job ended.
    async fn end(self, end: String, steps: usize, error_mm: Option<f64>) {
        self.hold.release().await;
        lock(&self.shared.jobs).finish(JobSummary {
            job: self.started.job,
            what: self.what,
            end,
            steps,
            error_mm,
            seconds: self.started.started.elapsed().as_secs_f64(),
        });
    }
}

/// Forwards a job's measured steps to `<ns>/motion/progress` until the
/// mover is dropped.
async fn publish_steps(
    shared: Arc<Shared>,
    mut rx: mpsc::UnboundedReceiver<StepEvent>,
    job: String,
    point: Arc<AtomicUsize>,
    points: Option<usize>,
    started: Instant,
) {
    let key = shared.keys.motion_progress();
    while let Some(e) = rx.recv().await {
        let p = MoveProgress {
            job: job.clone(),
            point: points.map(|_| point.load(Ordering::SeqCst)),
            points,
            target: e.target,
            step: e.index,
            kind: e.kind,
            predicted_mm: e.predicted_mm,
            reached: e.step.reached,
            error_mm: e.step.error_mm,
            error_deg: e.step.error_deg,
            times_ms: e.step.times_ms,
            stamp_ns: e.step.stamp_ns,
            elapsed_ms: started.elapsed().as_secs_f64() * 1000.0,
        };
        let body = serde_json::to_vec(&p).unwrap_or_default();
        if let Err(e) = shared
            .session
            .put(&key, body)
            .encoding(Encoding::APPLICATION_JSON)
            .await
        {
            tracing::warn!("cannot publish progress: {e}");
        }
    }
}

/// How a move ended, in a word or two.
pub fn end_text(end: &MoveEnd) -> String {
    match end {
        MoveEnd::OpenLoop => "open loop".into(),
        MoveEnd::Tolerance => "within tolerance".into(),
        MoveEnd::NoImprovement => "no improvement".into(),
        MoveEnd::StepLimit => "step limit".into(),
        MoveEnd::Unreachable => "unreachable".into(),
        MoveEnd::Stopped(why) => format!("stopped: {why}"),
    }
}

fn steering_text(s: &Steering) -> &'static str {
    if s.closed_loop {
        "closed loop"
    } else {
        "open loop"
    }
}

async fn answer_move(shared: Arc<Shared>, query: zenoh::query::Query) {
    let result = run_move(&shared, &query).await;
    reply(&query, result).await;
}

async fn run_move(
    shared: &Arc<Shared>,
    query: &zenoh::query::Query,
) -> Result<MoveReport, ErrorReply> {
    let req: MoveRequest = parse_request(query)?;
    req.check().map_err(ErrorReply::bad_request)?;
    let what = format!(
        "move to {} {}",
        show3(req.target.position_mm),
        steering_text(&req.steer)
    );
    let job = Job::begin(shared, "move", what, None).await?;
    let result = match job.mover(req.steer.pose_source, req.steer.wait_s).await {
        Ok(mut mover) => mover.move_to(req.target, &req.steer, !req.from_here).await,
        Err(e) => Err(e),
    };
    job.conclude(result, |r| {
        (
            end_text(&r.end),
            r.steps.len(),
            r.last().map(|s| s.error_mm),
        )
    })
    .await
}

async fn answer_path(shared: Arc<Shared>, query: zenoh::query::Query) {
    let result = run_path(&shared, &query).await;
    reply(&query, result).await;
}

async fn run_path(
    shared: &Arc<Shared>,
    query: &zenoh::query::Query,
) -> Result<PathReport, ErrorReply> {
    let req: PathRequest = parse_request(query)?;
    req.check().map_err(ErrorReply::bad_request)?;
    let points = req.points().len();
    let what = match &req.shape {
        Some(s) => format!(
            "{:?} of {} mm at {}, {points} points, {}",
            s.kind,
            s.size_mm,
            show3(s.center_mm),
            steering_text(&req.steer)
        )
        .to_lowercase(),
        None => format!("path of {points} targets, {}", steering_text(&req.steer)),
    };
    let job = Job::begin(shared, "path", what, Some(points)).await?;
    let point = job.point.clone();
    let result = match job.mover(req.steer.pose_source, req.steer.wait_s).await {
        Ok(mut mover) => path::run(&mut mover, &req, |i| point.store(i, Ordering::SeqCst)).await,
        Err(e) => Err(e),
    };
    job.conclude(result, |r| {
        let steps = r.moves.iter().map(|m| m.steps.len()).sum();
        let end = match r.moves.last().map(|m| &m.end) {
            Some(MoveEnd::Stopped(why)) => format!("stopped: {why}"),
            _ => format!("{} of {} points", r.moves.len(), r.targets),
        };
        (end, steps, r.error_mm.map(|e| e.mean))
    })
    .await
}

async fn answer_drive(shared: Arc<Shared>, query: zenoh::query::Query) {
    let result = run_drive(&shared, &query).await;
    reply(&query, result).await;
}

async fn run_drive(
    shared: &Arc<Shared>,
    query: &zenoh::query::Query,
) -> Result<DriveReply, ErrorReply> {
    let req: DriveRequest = parse_request(query)?;
    if !(req.wait_s.is_finite() && (0.5..=600.0).contains(&req.wait_s)) {
        return Err(ErrorReply::bad_request(format!(
            "field `wait_s`: expected 0.5 to 600 s, got {}",
            req.wait_s
        )));
    }
    let what = match &req.times_ms {
        Some(t) => format!("drive to {t:?} ms"),
        None if req.commands.is_empty() => "measure".to_string(),
        None => format!("{} valve commands", req.commands.len()),
    };
    let job = Job::begin(shared, "drive", what, None).await?;
    let result = match job.mover(req.pose_source, req.wait_s).await {
        Ok(mut mover) => drive(&mut mover, &req).await,
        Err(e) => Err(e),
    };
    job.conclude(result, |r| {
        ("done".into(), usize::from(r.pose.is_some()), None)
    })
    .await
}

/// The experiments' step: vent, set, commands, measure (each as asked).
async fn drive(mover: &mut Mover, req: &DriveRequest) -> Result<DriveReply, Failed> {
    if req.from_zero {
        mover.empty().await?;
    }
    let mut measured = None;
    match (&req.times_ms, req.commands.is_empty() && req.measure) {
        (Some(t), true) => measured = Some(mover.drive(t).await?),
        (Some(t), false) => {
            mover
                .command(&ValveCommand::Set {
                    times_ms: t.clone(),
                })
                .await?
        }
        (None, _) => {}
    }
    for c in &req.commands {
        mover.command(c).await?;
    }
    if req.measure && measured.is_none() {
        let m = mover.measure().await?;
        mover.held(None).await?;
        measured = Some(m);
    }
    Ok(DriveReply {
        times_ms: mover.current().to_vec(),
        pose: measured.map(|m| m.0),
        stamp_ns: measured.map(|m| m.1),
    })
}
