//! Campaigns inside the recorder, so a long one survives the terminal that
//! started it: start, resume, stop, status over `<ns>/recorder/campaign`,
//! progress on `<ns>/recorder/progress`. One campaign at a time: a second is
//! refused with the first's id.
//!
//! A campaign holds the valves (the gateway's hold, [`paul_rig::hold`]) as
//! `campaign <id>` from before its start reply to its end, stop or give-up,
//! so nothing else drives them meanwhile; one asked while another tool holds
//! them is refused with `busy`, naming that tool. When the gateway does not
//! answer at the start, the run takes the hold as its first step, once the
//! gateway is there (and fails, saying why, if another tool holds it then).

pub mod file;
pub mod run;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use paul_common::dataset::DatasetInfo;
use paul_common::msg::{
    CampaignProgress, CampaignRequest, CampaignState, CampaignStrategy, ErrorKind, ErrorReply,
    PoseSource, Protocol, SampleMeta, SampleSource, SimControl,
};
use paul_common::scene::SceneBuilder;
use paul_common::{Keys, LoadedConfig};
use tokio::sync::watch;
use zenoh::bytes::Encoding;

use file::CampaignFile;
use paul_rig::settle::default_params;
use paul_rig::times::TimeRules;
use paul_rig::{Hold, HoldError, Rig};

/// The progress of the current campaign, shared with its task.
#[derive(Clone)]
pub struct Shared {
    progress: Arc<Mutex<CampaignProgress>>,
    session: zenoh::Session,
    key: String,
}

impl Shared {
    pub fn update(&self, f: impl FnOnce(&mut CampaignProgress)) {
        let mut p = self.progress.lock().unwrap_or_else(|e| e.into_inner());
        f(&mut p);
        p.stamp_ns = paul_common::now_ns();
    }

    pub fn snapshot(&self) -> CampaignProgress {
        self.progress
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    /// Publishes the progress on `<ns>/recorder/progress`.
    pub async fn publish(&self) {
        if let Ok(body) = serde_json::to_vec(&self.snapshot()) {
            let _ = self
                .session
                .put(&self.key, body)
                .encoding(Encoding::APPLICATION_JSON)
                .await;
        }
    }
}

struct Running {
    shared: Shared,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

/// The recorder's campaigns: at most one running, the last one remembered.
pub struct Campaigns {
    config: LoadedConfig,
    session: zenoh::Session,
    keys: Keys,
    current: Option<Running>,
}

fn refuse(kind: ErrorKind, detail: impl Into<String>) -> ErrorReply {
    ErrorReply::new(kind, detail)
}

impl Campaigns {
    pub fn new(config: LoadedConfig, session: zenoh::Session, keys: Keys) -> Self {
        Self {
            config,
            session,
            keys,
            current: None,
        }
    }

    fn time_scale(&self) -> f64 {
        self.config.rig.rig.time_scale
    }

    /// The current or last campaign.
    pub fn status(&self) -> Option<CampaignProgress> {
        self.current.as_ref().map(|r| r.shared.snapshot())
    }

    fn busy(&self) -> Option<ErrorReply> {
        let r = self.current.as_ref()?;
        let p = r.shared.snapshot();
        (!r.task.is_finished()).then(|| {
            refuse(
                ErrorKind::Busy,
                format!(
                    "campaign `{}` is running ({}, {} of {} recorded): `paulctl campaign stop` it first",
                    p.id,
                    p.out.display(),
                    p.recorded,
                    p.total
                ),
            )
        })
    }

    /// Takes the valves' hold for the campaign `id` about to start:
    /// `busy` (naming the holder) while another tool holds them; `None`
    /// when the gateway does not answer (the run takes it, waiting for the
    /// gateway as for any other service).
    async fn hold(&self, id: &str, what: &str) -> Result<Option<Hold>, ErrorReply> {
        match Hold::take(&self.session, &self.keys, &holder(id), what).await {
            Ok(hold) => Ok(Some(hold)),
            Err(HoldError::NoGateway(why)) => {
                tracing::warn!(
                    "campaign {id}: the gateway did not answer ({why}); the run takes the hold"
                );
                Ok(None)
            }
            Err(e) => Err(refuse(e.kind(), e.to_string())),
        }
    }

    fn resolve(&self, out: &Path) -> PathBuf {
        if out.is_absolute() {
            out.to_path_buf()
        } else {
            self.config.resolve(&self.config.rig.recorder.dir).join(out)
        }
    }

    fn check(&self, r: &CampaignRequest) -> Result<(), ErrorReply> {
        let budget = self.config.rig.safety.budget_ms;
        if !(r.t_max_ms.is_finite() && r.t_max_ms > 0.0 && r.t_max_ms <= budget) {
            return Err(ErrorReply::bad_request(format!(
                "t_max_ms: expected more than 0 and at most the budget ({budget} ms), got {}",
                r.t_max_ms
            )));
        }
        if r.samples == 0 {
            return Err(ErrorReply::bad_request("samples: expected at least 1"));
        }
        if let Some(g) = r
            .payload_g
            .filter(|g| !(g.is_finite() && (0.0..=500.0).contains(g)))
        {
            return Err(ErrorReply::bad_request(format!(
                "payload_g: expected 0 to 500 g, got {g}"
            )));
        }
        if let Some(s) = &r.settle {
            let ok = [s.window_ms, s.threshold_mm, s.timeout_ms]
                .iter()
                .all(|v| v.is_finite() && *v > 0.0);
            if !ok {
                return Err(ErrorReply::bad_request(
                    "settle: window_ms, threshold_mm and timeout_ms must be positive numbers",
                ));
            }
        }
        Ok(())
    }

    /// Starts a new campaign writing `request.out` (which must not exist).
    pub async fn start(
        &mut self,
        mut request: CampaignRequest,
    ) -> Result<CampaignProgress, ErrorReply> {
        if let Some(e) = self.busy() {
            return Err(e);
        }
        self.check(&request)?;
        request.out = self.resolve(&request.out);
        if request.out.exists() {
            return Err(refuse(
                ErrorKind::BadRequest,
                format!(
                    "out: {} exists; a campaign never overwrites a file: `paulctl campaign resume --out {}` continues it, or choose another --out",
                    request.out.display(),
                    request.out.display()
                ),
            ));
        }
        if let Some(dir) = request.out.parent() {
            std::fs::create_dir_all(dir).map_err(|e| {
                refuse(
                    ErrorKind::Internal,
                    format!("cannot create {}: {e}", dir.display()),
                )
            })?;
        }
        let dataset = request.dataset.clone().unwrap_or_else(|| {
            request
                .out
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "campaign".into())
        });
        // The valves first: nothing is written while another tool holds them.
        let hold = self.hold(&dataset, &what(&request, None)).await?;
        let source = match request.pose_source {
            PoseSource::Beacon => SampleSource::Camera,
            PoseSource::Truth => SampleSource::Truth,
        };
        let info = DatasetInfo::new(&self.config.rig.rig.id, &dataset, source, request.t_max_ms);
        let file = CampaignFile::create(
            &request.out,
            &info,
            &request,
            &self.keys.dataset_sample(),
            &self.keys.recorder_progress(),
        )
        .map_err(|e| refuse(ErrorKind::Internal, e.to_string()))?
        .with_scene(SceneBuilder::from_config(&self.config).0);
        self.launch(request, info, file, BTreeSet::new(), (0, 0), hold)
            .await
    }

    /// Continues the campaign of `out` after a crash or a stop.
    pub async fn resume(&mut self, out: &Path) -> Result<CampaignProgress, ErrorReply> {
        if let Some(e) = self.busy() {
            return Err(e);
        }
        let out = self.resolve(out);
        if !out.exists() {
            return Err(refuse(
                ErrorKind::NotFound,
                format!("out: {} does not exist", out.display()),
            ));
        }
        // The valves first: the file is not touched while another tool holds them.
        let found = CampaignFile::recover(&out)
            .map_err(|e| refuse(ErrorKind::BadRequest, e.to_string()))?;
        let hold = self
            .hold(
                &found.info.dataset,
                &what(&found.request, Some(found.samples.len())),
            )
            .await?;
        drop(found);
        let (file, rec) = CampaignFile::resume(
            &out,
            &self.keys.dataset_sample(),
            &self.keys.recorder_progress(),
        )
        .map_err(|e| refuse(ErrorKind::BadRequest, e.to_string()))?;
        let file = file.with_scene(SceneBuilder::from_config(&self.config).0);
        let mut done: BTreeSet<u64> = rec.samples.iter().map(|s| s.index).collect();
        let recorded = done.len() as u64;
        let mut failures = 0;
        for e in &rec.events {
            if let paul_common::msg::CampaignEvent::Discarded { index, .. } = e {
                if done.insert(*index) {
                    failures += 1;
                }
            }
        }
        let mut request = rec.request;
        request.out = out;
        self.launch(request, rec.info, file, done, (recorded, failures), hold)
            .await
    }

    async fn launch(
        &mut self,
        request: CampaignRequest,
        info: DatasetInfo,
        file: CampaignFile,
        done: BTreeSet<u64>,
        (recorded, failures): (u64, u64),
        hold: Option<Hold>,
    ) -> Result<CampaignProgress, ErrorReply> {
        let rig_cfg = &self.config.rig;
        let payload_g = request
            .payload_g
            .or(rig_cfg.sim.as_ref().map(|s| s.payload_g))
            .unwrap_or(0.0);
        if let (Some(g), Some(_)) = (request.payload_g, rig_cfg.sim.as_ref()) {
            // The simulated rig carries the payload asked for (best effort).
            let _ = paul_common::query::query::<serde::de::IgnoredAny>(
                &self.session,
                &self.keys.sim_control(),
                &SimControl::Payload { grams: g },
                Duration::from_secs(5),
            )
            .await;
        }
        let progress = CampaignProgress {
            id: info.dataset.clone(),
            out: request.out.clone(),
            state: CampaignState::Running,
            waiting_for: None,
            protocol: request.protocol,
            pose_source: request.pose_source,
            strategy: request.strategy,
            total: request.samples,
            recorded,
            failures,
            retries: 0,
            index: None,
            rig_s: 0.0,
            wall_s: 0.0,
            samples_per_rig_hour: 0.0,
            eta_s: None,
            error: None,
            stamp_ns: paul_common::now_ns(),
        };
        let shared = Shared {
            progress: Arc::new(Mutex::new(progress)),
            session: self.session.clone(),
            key: self.keys.recorder_progress(),
        };
        let (stop_tx, stop) = watch::channel(false);
        let (waiting_tx, mut waiting_rx) = watch::channel(None::<String>);
        let wait = Duration::from_secs_f64(request.wait_s.unwrap_or(30.0).clamp(0.5, 3600.0));
        let mut rig = Rig::open(
            self.session.clone(),
            self.keys.clone(),
            request.pose_source,
            self.time_scale(),
            wait,
            stop.clone(),
            waiting_tx,
        )
        .await
        .map_err(|e| {
            refuse(
                ErrorKind::Internal,
                format!("cannot subscribe to poses: {e}"),
            )
        })?;
        let what = what(&request, (recorded > 0).then_some(recorded as usize));
        if let Some(h) = &hold {
            rig.holder = Some(h.holder().to_string());
        }
        let plan = run::Plan {
            rules: TimeRules {
                t_max_ms: request.t_max_ms,
                ..TimeRules::of_rig(rig_cfg)
            },
            settle: request.settle.unwrap_or_else(default_params),
            meta: SampleMeta {
                pressure_bar: rig_cfg.rig.line_pressure_bar,
                // No temperature sensor on the bench: the lab's nominal 21 °C.
                temperature_c: 21.0,
                payload_g,
            },
            holder: holder(&info.dataset),
            what,
            request,
            info,
            done,
        };
        // Mirror "waiting for ..." into the progress.
        let mirror = shared.clone();
        tokio::spawn(async move {
            while waiting_rx.changed().await.is_ok() {
                let w = waiting_rx.borrow_and_update().clone();
                mirror.update(|p| {
                    if matches!(p.state, CampaignState::Running | CampaignState::Waiting) {
                        p.state = if w.is_some() {
                            CampaignState::Waiting
                        } else {
                            CampaignState::Running
                        };
                        p.waiting_for = w;
                    }
                });
                mirror.publish().await;
            }
        });
        let task = tokio::spawn(run::run(rig, hold, file, plan, shared.clone()));
        let snapshot = shared.snapshot();
        shared.publish().await;
        self.current = Some(Running {
            shared,
            stop: stop_tx,
            task,
        });
        Ok(snapshot)
    }

    /// Asks the running campaign to stop and waits for it (the arm back at
    /// zero, the file finished).
    pub async fn stop(&mut self) -> Result<CampaignProgress, ErrorReply> {
        let Some(r) = self.current.as_mut() else {
            return Err(refuse(
                ErrorKind::NotFound,
                "no campaign has run since the recorder started",
            ));
        };
        r.stop.send_replace(true);
        if !r.task.is_finished() {
            let _ = tokio::time::timeout(Duration::from_secs(90), &mut r.task).await;
        }
        Ok(r.shared.snapshot())
    }
}

/// The name a campaign holds the valves under.
pub fn holder(id: &str) -> String {
    format!("campaign {id}")
}

/// What a campaign says it does, for the refusal others get: its kind and
/// size, e.g. `uniform campaign, 1200 samples` (`resumed ..., 300 done`).
pub fn what(r: &CampaignRequest, resumed_with: Option<usize>) -> String {
    let strategy = match r.strategy {
        CampaignStrategy::Uniform => "uniform",
        CampaignStrategy::Adaptive => "adaptive",
    };
    let protocol = match r.protocol {
        Protocol::Ours => "",
        Protocol::Paper => ", the paper's protocol",
    };
    let resumed = match resumed_with {
        Some(n) => format!(
            "resumed {strategy} campaign, {} samples, {n} done",
            r.samples
        ),
        None => format!("{strategy} campaign, {} samples", r.samples),
    };
    format!("{resumed}{protocol}")
}
