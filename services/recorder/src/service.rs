//! The zenoh side: `<ns>/recorder/control` (recordings) and
//! `<ns>/recorder/campaign` (campaigns), each served by one task that answers
//! its queries in turn (bounded: one handler per queryable). A bad request is
//! answered with an error and never stops the service.

use std::future::Future;
use std::path::{Path, PathBuf};

use paul_common::msg::{
    CampaignControl, CampaignStatus, ErrorKind, ErrorReply, RecordControl, RecordStatus,
};
use paul_common::query::{parse_request, reply};
use paul_common::scene::SceneBuilder;
use paul_common::{Keys, LoadedConfig};

use crate::campaign::Campaigns;
use crate::record::{idle, Recording};
use crate::session::SplitPolicy;
use crate::RecorderError;

/// Runs the recorder until `shutdown` resolves; then stops the recording
/// and the campaign, each with its file finished.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    shutdown: impl Future<Output = ()>,
) -> Result<(), RecorderError> {
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let control = session.declare_queryable(keys.recorder_control()).await?;
    let campaign_q = session.declare_queryable(keys.recorder_campaign()).await?;
    let dir = config.resolve(&config.rig.recorder.dir);
    let mut recording: Option<Recording> = None;
    let mut last: RecordStatus = idle();
    // The live view's scene, drawn into every recording (rig geometry and
    // the calibration's cameras as they are at start).
    let (scene, problem) = SceneBuilder::from_config(&config);
    if let Some(p) = problem {
        tracing::warn!("recordings will have no camera frames: {p}");
    }
    let mut campaigns = Campaigns::new(config, session.clone(), keys.clone());
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = control.recv_async() => {
                let Ok(q) = q else { break };
                let req: Result<RecordControl, ErrorReply> = parse_request(&q);
                let result = match req {
                    Ok(r) => handle_record(r, &session, &keys, &dir, &scene, &mut recording, &mut last).await,
                    Err(e) => Err(e),
                };
                reply(&q, result).await;
            }
            q = campaign_q.recv_async() => {
                let Ok(q) = q else { break };
                let req: Result<CampaignControl, ErrorReply> = parse_request(&q);
                let result = match req {
                    Ok(r) => handle_campaign(r, &mut campaigns).await,
                    Err(e) => Err(e),
                };
                reply(&q, result).await;
            }
        }
    }
    if let Some(r) = recording.take() {
        r.stop().await;
    }
    let _ = campaigns.stop().await;
    Ok(())
}

async fn handle_record(
    req: RecordControl,
    session: &zenoh::Session,
    keys: &Keys,
    dir: &Path,
    scene: &SceneBuilder,
    recording: &mut Option<Recording>,
    last: &mut RecordStatus,
) -> Result<RecordStatus, ErrorReply> {
    // A recording that stopped on its own (a full disk) is finished first.
    if recording.as_ref().is_some_and(Recording::failed) {
        if let Some(r) = recording.take() {
            *last = r.stop().await;
        }
    }
    match req {
        RecordControl::Status => Ok(recording
            .as_ref()
            .map(Recording::status)
            .unwrap_or_else(|| last.clone())),
        RecordControl::Stop => match recording.take() {
            Some(r) => {
                *last = r.stop().await;
                Ok(last.clone())
            }
            None => Err(ErrorReply::new(
                ErrorKind::NotFound,
                "no recording is running: `paulctl record start KEY...` starts one",
            )),
        },
        RecordControl::Start {
            keys: exprs,
            out,
            split_bytes,
            split_s,
        } => {
            if let Some(r) = recording.as_ref() {
                let s = r.status();
                return Err(ErrorReply::new(
                    ErrorKind::Busy,
                    format!(
                        "recording `{}` is running ({:?}): `paulctl record stop` it first",
                        s.id.unwrap_or_default(),
                        s.files.last()
                    ),
                ));
            }
            if let Some(s) = split_s.filter(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(ErrorReply::bad_request(format!(
                    "split_s: expected a positive number of seconds, got {s}"
                )));
            }
            if split_bytes == Some(0) {
                return Err(ErrorReply::bad_request("split_bytes: expected more than 0"));
            }
            let out = out.unwrap_or_else(|| PathBuf::from(default_name()));
            let out = if out.is_absolute() {
                out
            } else {
                dir.join(out)
            };
            let policy = SplitPolicy {
                max_bytes: split_bytes,
                max_duration_ns: split_s.map(|s| (s * 1e9) as u64),
                ..SplitPolicy::default()
            };
            let r = Recording::start(session, keys.namespace(), exprs, out, policy, scene.clone())
                .await?;
            let s = r.status();
            *recording = Some(r);
            Ok(s)
        }
    }
}

/// `rec-<UTC time>`, e.g. `rec-20240501T120102Z`.
fn default_name() -> String {
    format!(
        "rec-{}",
        paul_common::utc::Civil::from_ns(paul_common::now_ns()).compact()
    )
}

async fn handle_campaign(
    req: CampaignControl,
    campaigns: &mut Campaigns,
) -> Result<CampaignStatus, ErrorReply> {
    let campaign = match req {
        CampaignControl::Status => campaigns.status(),
        CampaignControl::Start { request } => Some(campaigns.start(request).await?),
        CampaignControl::Resume { out } => Some(campaigns.resume(&out).await?),
        CampaignControl::Stop => Some(campaigns.stop().await?),
    };
    Ok(CampaignStatus { campaign })
}

#[cfg(test)]
mod tests {
    #[test]
    fn default_names_carry_the_utc_time() {
        let n = super::default_name();
        assert!(
            n.starts_with("rec-20") && n.ends_with('Z') && n.len() == 20,
            "{n}"
        );
    }
}
