//! The campaign's view of the rig over zenoh: the valve gateway (set a
//! state, vent, re-arm), the pose stream as [`Obs`], the rig's clock, and
//! the solver's suggestions (adaptive campaigns). Waits for an absent
//! service while saying what it waits for, then gives up.

use std::time::{Duration, Instant};

use paul_common::msg::{
    BeaconPose, ErrorKind, PoseSource, SimTruth, SuggestReply, SuggestRequest, ValveCommand,
    ValveReply, ValveRequest, ValveState,
};
use paul_common::query::{query, QueryError};
use paul_common::Keys;
use tokio::sync::{mpsc, watch};

use paul_common::msg::SettleParams;

use crate::hold::{Hold, HoldError};
use crate::settle::{Obs, Settled, Settler, Unsettled};

/// Why a campaign step did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum Abort {
    /// Stop was asked.
    Stopped,
    /// A service stayed absent: what was waited for.
    GaveUp(String),
    /// The gateway refused in a way a retry does not fix.
    Refused(String),
    /// The serial link to the bench failed while a command ran (its outcome
    /// is unknown): back to zero and measure again.
    Link(String),
}

/// What the campaign reports while it waits.
pub type Waiting = watch::Sender<Option<String>>;

/// The rig as one campaign sees it.
pub struct Rig {
    pub session: zenoh::Session,
    pub keys: Keys,
    pub pose_source: PoseSource,
    pub time_scale: f64,
    pub wait: Duration,
    pub poses: mpsc::UnboundedReceiver<Obs>,
    pub stop: watch::Receiver<bool>,
    pub waiting: Waiting,
    /// The name every valve command is sent as: the holder of the valves'
    /// hold ([`crate::hold`]), when this rig's user holds them.
    pub holder: Option<String>,
    /// Rig time of the newest pose seen, ms.
    latest_rig_ms: Option<f64>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

/// Longest a valve command may take, wall.
const COMMAND_TIMEOUT: Duration = Duration::from_secs(60);
/// Longest a suggest query may take, wall.
const SUGGEST_TIMEOUT: Duration = Duration::from_secs(30);

impl Rig {
    /// Subscribes to the pose stream of `pose_source`.
    pub async fn open(
        session: zenoh::Session,
        keys: Keys,
        pose_source: PoseSource,
        time_scale: f64,
        wait: Duration,
        stop: watch::Receiver<bool>,
        waiting: Waiting,
    ) -> Result<Self, zenoh::Error> {
        let (tx, poses) = mpsc::unbounded_channel();
        let key = match pose_source {
            PoseSource::Beacon => keys.beacon_pose(),
            PoseSource::Truth => keys.sim_truth(),
        };
        let scale = time_scale;
        let subscriber = session
            .declare_subscriber(key)
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                if let Some(obs) = parse_obs(pose_source, &bytes, scale) {
                    let _ = tx.send(obs);
                }
            })
            .await?;
        Ok(Self {
            session,
            keys,
            pose_source,
            time_scale,
            wait,
            poses,
            stop,
            waiting,
            holder: None,
            latest_rig_ms: None,
            _subscriber: subscriber,
        })
    }

    /// Who publishes the poses, for "waiting for ..." messages.
    pub fn pose_origin(&self) -> String {
        match self.pose_source {
            PoseSource::Beacon => {
                format!("poses on {} (paul-triangulator)", self.keys.beacon_pose())
            }
            PoseSource::Truth => format!("truth on {} (paul-sim)", self.keys.sim_truth()),
        }
    }

    pub fn stopped(&self) -> bool {
        *self.stop.borrow()
    }

    /// Takes the valves' hold as `holder` (see [`Hold::take`]) and sends
    /// every later command as that holder; waits for an absent gateway up
    /// to `wait`, saying so. Another tool holding the valves is
    /// [`Abort::Refused`] with the gateway's sentence.
    pub async fn take_hold(&mut self, holder: &str, what: &str) -> Result<Hold, Abort> {
        let started = Instant::now();
        loop {
            if self.stopped() {
                return Err(Abort::Stopped);
            }
            match Hold::take(&self.session, &self.keys, holder, what).await {
                Ok(hold) => {
                    self.waiting.send_replace(None);
                    self.holder = Some(holder.to_string());
                    return Ok(hold);
                }
                Err(HoldError::NoGateway(_)) => {
                    let what = format!(
                        "the valve gateway (paul-valves) on {}",
                        self.keys.valves_command()
                    );
                    self.wait_a_bit(started, what).await?;
                }
                Err(HoldError::Busy(why)) => return Err(Abort::Refused(format!("busy: {why}"))),
                Err(e) => return Err(Abort::Refused(e.to_string())),
            }
        }
    }

    /// Sends a valve command (as [`Rig::holder`]), waiting for an absent
    /// gateway up to `wait` and re-arming a latched bench once.
    pub async fn command(&mut self, cmd: &ValveCommand) -> Result<ValveReply, Abort> {
        let key = self.keys.valves_command();
        let req = ValveRequest::new(cmd.clone(), self.holder.as_deref());
        let started = Instant::now();
        let mut rearmed = false;
        loop {
            if self.stopped() {
                return Err(Abort::Stopped);
            }
            match query::<ValveReply>(&self.session, &key, &req, COMMAND_TIMEOUT).await {
                Ok(reply) => {
                    self.waiting.send_replace(None);
                    return Ok(reply);
                }
                Err(QueryError::Refused { reply, .. })
                    if reply.error == ErrorKind::Latched && !rearmed =>
                {
                    tracing::warn!("bench latched ({}): re-arming once", reply.detail);
                    rearmed = true;
                    let _ = query::<ValveReply>(
                        &self.session,
                        &key,
                        &ValveRequest::new(ValveCommand::Rearm, self.holder.as_deref()),
                        COMMAND_TIMEOUT,
                    )
                    .await;
                }
                Err(QueryError::Refused { reply, .. })
                    if reply.error == ErrorKind::Disconnected =>
                {
                    self.wait_a_bit(started, format!("the bench to connect ({})", reply.detail))
                        .await?;
                }
                Err(QueryError::Refused { reply, .. }) if reply.error == ErrorKind::Estopped => {
                    return Err(Abort::Refused(format!(
                        "the rig was e-stopped ({}): re-arm it yourself (`paulctl valves rearm`), \
                         then resume",
                        reply.detail
                    )));
                }
                Err(QueryError::Refused { reply, .. }) if reply.error == ErrorKind::Link => {
                    return Err(Abort::Link(format!("{}: {}", reply.error, reply.detail)));
                }
                Err(QueryError::Refused { reply, .. }) => {
                    return Err(Abort::Refused(format!("{}: {}", reply.error, reply.detail)));
                }
                Err(_) => {
                    let what = format!("the valve gateway (paul-valves) on {key}");
                    self.wait_a_bit(started, what).await?;
                }
            }
        }
    }

    /// `count` time vectors from the solver's `suggest` (ms, unchecked),
    /// waiting for an absent solver, or one whose model is not fitted yet,
    /// up to `wait`.
    pub async fn suggest(&mut self, count: usize, t_max_ms: f64) -> Result<Vec<Vec<f64>>, Abort> {
        let key = self.keys.solver_suggest();
        let req = SuggestRequest {
            count,
            t_max_ms: Some(t_max_ms),
        };
        let started = Instant::now();
        loop {
            if self.stopped() {
                return Err(Abort::Stopped);
            }
            match query::<SuggestReply>(&self.session, &key, &req, SUGGEST_TIMEOUT).await {
                Ok(reply) => {
                    self.waiting.send_replace(None);
                    return Ok(reply.times_ms);
                }
                Err(QueryError::Refused { reply, .. }) if reply.error == ErrorKind::Unavailable => {
                    let what = format!("the solver's model ({})", reply.detail);
                    self.wait_a_bit(started, what).await?;
                }
                Err(QueryError::Refused { reply, .. }) => {
                    return Err(Abort::Refused(format!(
                        "the solver refused to suggest times ({}: {})",
                        reply.error, reply.detail
                    )));
                }
                Err(_) => {
                    let what = format!("the solver (paul-solver) on {key}");
                    self.wait_a_bit(started, what).await?;
                }
            }
        }
    }

    /// Back to zero the way the paper's `Deflate()` does it: every exhaust
    /// open (`vent_all`), until the gateway's fill estimate of every bladder
    /// is empty. Exhausting each bladder for its estimated fill (a `set` to
    /// zero) leaves the air the valve's slow opening did not let out, so the
    /// next sample would start from a fuller arm than the dataset says.
    pub async fn vent_empty(&mut self) -> Result<(), Abort> {
        let state = self
            .session
            .declare_subscriber(self.keys.valves_state())
            .await
            .map_err(|e| Abort::Refused(format!("cannot watch the valve state: {e}")))?;
        self.command(&ValveCommand::VentAll).await?;
        let started = Instant::now();
        loop {
            if self.stopped() {
                return Err(Abort::Stopped);
            }
            let got = tokio::time::timeout(Duration::from_secs(1), state.recv_async()).await;
            if let Ok(Ok(s)) = got {
                if let Ok(v) = serde_json::from_slice::<ValveState>(&s.payload().to_bytes()) {
                    if v.all_empty() {
                        return Ok(());
                    }
                }
            }
            if started.elapsed() >= self.wait {
                return Err(Abort::GaveUp(format!(
                    "the bladders to vent empty ({})",
                    self.keys.valves_state()
                )));
            }
        }
    }

    async fn wait_a_bit(&mut self, since: Instant, what: String) -> Result<(), Abort> {
        // Said before giving up, so a watcher always learns what was missing.
        if self.waiting.borrow().as_deref() != Some(what.as_str()) {
            tracing::warn!("waiting for {what}");
            self.waiting.send_replace(Some(what.clone()));
        }
        if since.elapsed() >= self.wait {
            return Err(Abort::GaveUp(what));
        }
        self.sleep_wall(Duration::from_millis(250)).await
    }

    /// Sleeps `d` of wall time unless stopped.
    pub async fn sleep_wall(&mut self, d: Duration) -> Result<(), Abort> {
        let mut stop = self.stop.clone();
        tokio::select! {
            _ = tokio::time::sleep(d) => Ok(()),
            _ = stop.wait_for(|s| *s) => Err(Abort::Stopped),
        }
    }

    /// Sleeps `ms` of rig time (a fixed pause: the paper protocol only).
    pub async fn sleep_rig_ms(&mut self, ms: f64) -> Result<(), Abort> {
        let wall = Duration::from_secs_f64((ms / 1000.0 / self.time_scale).max(0.0));
        self.sleep_wall(wall).await
    }

    /// The next pose stamped at or after `after_ns`; waits for an absent
    /// pose stream up to `wait`, saying so.
    pub async fn next_pose(&mut self, after_ns: u64) -> Result<Obs, Abort> {
        let started = Instant::now();
        let mut stop = self.stop.clone();
        loop {
            let got = tokio::select! {
                o = tokio::time::timeout(Duration::from_secs(1), self.poses.recv()) => o,
                _ = stop.wait_for(|s| *s) => return Err(Abort::Stopped),
            };
            if let Ok(Some(o)) = &got {
                self.latest_rig_ms = Some(o.rig_ms);
            }
            match got {
                Ok(Some(o)) if o.stamp_ns >= after_ns => {
                    if self.waiting.borrow().is_some() {
                        self.waiting.send_replace(None);
                    }
                    return Ok(o);
                }
                Ok(Some(_)) => {}
                Ok(None) => return Err(Abort::GaveUp(self.pose_origin())),
                Err(_) => {
                    let what = self.pose_origin();
                    if started.elapsed() >= self.wait {
                        return Err(Abort::GaveUp(what));
                    }
                    if self.waiting.borrow().as_deref() != Some(what.as_str()) {
                        tracing::warn!("waiting for {what}");
                        self.waiting.send_replace(Some(what));
                    }
                }
            }
        }
    }
    /// The rig time of the newest pose seen so far, ms (the ones waiting
    /// are read and dropped).
    pub fn latest_rig_ms(&mut self) -> Option<f64> {
        while let Ok(o) = self.poses.try_recv() {
            self.latest_rig_ms = Some(o.rig_ms);
        }
        self.latest_rig_ms
    }

    /// Waits for the poses stamped at or after `after_ns` to settle (the
    /// rule of `params`): the settled pose, or why it did not settle.
    pub async fn settle(
        &mut self,
        params: SettleParams,
        after_ns: u64,
    ) -> Result<Result<Settled, Unsettled>, Abort> {
        let mut settler = Settler::new(params);
        loop {
            let obs = self.next_pose(after_ns).await?;
            if let Some(decided) = settler.push(obs) {
                return Ok(decided);
            }
        }
    }
}

/// One pose message as an observation; rig time from the simulator's clock
/// for truth, from the stamp times the time scale for beacon poses.
pub fn parse_obs(source: PoseSource, bytes: &[u8], time_scale: f64) -> Option<Obs> {
    match source {
        PoseSource::Truth => {
            let t: SimTruth = serde_json::from_slice(bytes).ok()?;
            Some(Obs {
                rig_ms: t.sim_time_s * 1000.0,
                stamp_ns: t.stamp_ns,
                valid: true,
                spheres: t.spheres_mm,
                reprojection_px: 0.0,
            })
        }
        PoseSource::Beacon => {
            let p: BeaconPose = serde_json::from_slice(bytes).ok()?;
            Some(Obs {
                rig_ms: p.stamp_ns as f64 / 1e6 * time_scale,
                stamp_ns: p.stamp_ns,
                valid: p.valid,
                spheres: p.spheres_mm,
                reprojection_px: p.reprojection_px,
            })
        }
    }
}
