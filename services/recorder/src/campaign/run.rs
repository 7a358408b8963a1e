//! One campaign run: for every index still to do, set the state through the
//! gateway, wait until the pose has settled (or, `--protocol paper`, pause
//! for fixed times), record the sample, vent back to zero. A failed detection
//! is retried once, then the index is discarded and counted. The times are
//! uniform draws, or (`--strategy adaptive`) the solver's suggestions, asked
//! [`ADAPTIVE_ROUND`] at a time. The whole run holds the valves (taken here,
//! before the first valve command, when the start could not reach the
//! gateway), and gives them back at its end.

use std::collections::{BTreeSet, VecDeque};
use std::time::Instant;

use paul_common::dataset::DatasetInfo;
use paul_common::msg::{
    CampaignEvent, CampaignRequest, CampaignState, CampaignStrategy, DatasetSample, Protocol,
    SampleMeta, SettleParams, ValveCommand,
};
use zenoh::bytes::Encoding;

use super::file::CampaignFile;
use super::Shared;
use crate::seal::{is_disk_full, seal, Reserve};
use paul_rig::settle::{Settled, Settler, Unsettled};
use paul_rig::times::{times_for, within_rules, TimeRules};
use paul_rig::{Abort, Hold, Rig};

/// The paper's exhaust-all: 2 × 1500 ms (PAUL.m `Deflate()`), then a 3 s pause.
pub const PAPER_EXHAUST_MS: f64 = 3000.0;
pub const PAPER_REST_PAUSE_MS: f64 = 3000.0;
/// The paper protocol's pause between the fill and the capture, rig ms.
pub const PAPER_CAPTURE_PAUSE_MS: f64 = 1000.0;
/// The paper's camera retries when a sphere is not found.
pub const PAPER_CAPTURE_TRIES: u32 = 10;

/// Time vectors an adaptive campaign asks the solver for at once: few
/// enough that each round sees the samples of the last (the solver takes
/// them live and refits as they add up).
pub const ADAPTIVE_ROUND: u64 = 25;

/// What one run needs besides the rig.
pub struct Plan {
    pub request: CampaignRequest,
    pub info: DatasetInfo,
    pub rules: TimeRules,
    pub settle: SettleParams,
    pub done: BTreeSet<u64>,
    pub meta: SampleMeta,
    /// The name the campaign holds the valves under, and what it says it does.
    pub holder: String,
    pub what: String,
}

/// Runs the campaign to its end, a stop, or a give-up, holding the valves
/// (`hold`, or taken before the first valve command when the start could
/// not reach the gateway); the file is finished in every case (on a full
/// disk: with the reserve beside it released, and sealed without its index
/// when even that was not room enough), and the hold given back.
pub async fn run(
    mut rig: Rig,
    mut hold: Option<Hold>,
    mut file: CampaignFile,
    plan: Plan,
    shared: Shared,
) {
    let started = Instant::now();
    let path = file.path().to_path_buf();
    let mut reserve = Reserve::beside(&path);
    let result = campaign(&mut rig, &mut hold, &mut file, &plan, &shared, started).await;
    // Leave the arm at zero, whatever happened (best effort: the gateway may be gone).
    if hold.is_some() && !matches!(result, Err(Abort::GaveUp(_))) {
        let zero = ValveCommand::Set {
            times_ms: vec![0.0; plan.rules.segments * plan.rules.bladders_per_segment],
        };
        let (_stop_tx, stop) = tokio::sync::watch::channel(false);
        rig.stop = stop;
        rig.wait = std::time::Duration::from_secs(2);
        let _ = rig.command(&zero).await;
    }
    if let Some(h) = hold {
        h.release().await;
    }
    reserve.release();
    let finished = file.finish().map_err(|e| match seal(&path) {
        Ok(_) => format!(
            "cannot finish the file ({e}): closed without its index, the samples so far stay readable"
        ),
        Err(s) => format!("cannot finish the file ({e}) nor seal it ({s})"),
    });
    shared.update(|p| {
        p.index = None;
        p.waiting_for = None;
        match (&result, &finished) {
            (Err(Abort::Refused(why)), Err(fin)) => {
                p.state = CampaignState::Failed;
                p.error = Some(format!("{why}; {fin}"));
            }
            (_, Err(fin)) => {
                p.state = CampaignState::Failed;
                p.error = Some(fin.clone());
            }
            (Ok(()), _) => p.state = CampaignState::Done,
            (Err(Abort::Stopped), _) => p.state = CampaignState::Stopped,
            (Err(Abort::GaveUp(what)), _) => {
                p.state = CampaignState::Failed;
                p.error = Some(format!(
                    "gave up after {:.0} s waiting for {what}; the file so far is readable",
                    rig.wait.as_secs_f64()
                ));
            }
            (Err(Abort::Refused(why) | Abort::Link(why)), _) => {
                p.state = CampaignState::Failed;
                p.error = Some(why.clone());
            }
        }
    });
    shared.publish().await;
    let p = shared.snapshot();
    tracing::info!(
        "campaign {} {:?}: {} samples, {} discarded, {} retries, rig {:.1} s ({:.2} s per sample, {:.0} samples per rig-hour){}",
        p.id,
        p.state,
        p.recorded,
        p.failures,
        p.retries,
        p.rig_s,
        if p.recorded > 0 { p.rig_s / p.recorded as f64 } else { 0.0 },
        p.samples_per_rig_hour,
        p.error.map(|e| format!(": {e}")).unwrap_or_default()
    );
}

/// Takes the valves' hold unless the campaign has it (another tool holding
/// them ends the campaign, failed, naming it).
async fn hold_valves(rig: &mut Rig, hold: &mut Option<Hold>, plan: &Plan) -> Result<(), Abort> {
    if hold.is_none() {
        *hold = Some(rig.take_hold(&plan.holder, &plan.what).await?);
    }
    Ok(())
}

async fn campaign(
    rig: &mut Rig,
    hold: &mut Option<Hold>,
    file: &mut CampaignFile,
    plan: &Plan,
    shared: &Shared,
    started: Instant,
) -> Result<(), Abort> {
    let mut measured_this_run = 0u64;
    let path = file.path().to_path_buf();
    let write_err = |e: paul_common::dataset::DatasetError| {
        if is_disk_full(&e, &path) {
            Abort::Refused(format!(
                "the disk is full, the campaign stopped ({e}); the file so far is readable"
            ))
        } else {
            Abort::Refused(e.to_string())
        }
    };
    let run = CampaignEvent::Run {
        stamp_ns: paul_common::now_ns(),
        time_scale: rig.time_scale,
    };
    file.write_event(&run).map_err(write_err)?;
    // The cameras see the beacon only when its LEDs are lit.
    if rig.pose_source == paul_common::msg::PoseSource::Beacon {
        hold_valves(rig, hold, plan).await?;
        rig.command(&ValveCommand::Led { rgb: [255; 3] }).await?;
    }
    // The arm may hold air from a crashed run: back to zero and settled first.
    let first = rig.next_pose(0).await?;
    let first_rig_ms = first.rig_ms;
    hold_valves(rig, hold, plan).await?;
    back_to_zero(rig).await?;
    let after = paul_common::now_ns();
    if let Err(Unsettled::NoValidPose { seen }) = settle(rig, plan, after).await? {
        // Nothing to measure with: refused before the first index.
        return Err(Abort::Refused(format!(
            "the cameras see no beacon with the arm at rest ({seen} poses, none valid): check that the LEDs are lit, the cameras run and the calibration fits (`paulctl calibrate`)"
        )));
    }

    let mut suggested = VecDeque::new();
    for index in 0..plan.request.samples {
        if plan.done.contains(&index) {
            continue;
        }
        if rig.stopped() {
            return Err(Abort::Stopped);
        }
        shared.update(|p| p.index = Some(index));
        shared.publish().await;
        let times = match plan.request.strategy {
            CampaignStrategy::Uniform => times_for(&plan.rules, plan.request.seed, index),
            CampaignStrategy::Adaptive => next_suggested(rig, plan, index, &mut suggested).await?,
        };
        let (result, retried) = measure_again_on_link(rig, plan, &times, index).await?;
        let rig_ms_now = rig_now_ms(rig, started, first_rig_ms);
        match result {
            Ok(settled) => {
                let sample = build_sample(plan, index, &times, &settled);
                file.write_sample(&sample).map_err(write_err)?;
                if let Ok(body) = serde_json::to_vec(&sample) {
                    let _ = rig
                        .session
                        .put(rig.keys.dataset_sample(), body)
                        .encoding(Encoding::APPLICATION_JSON)
                        .await;
                }
                measured_this_run += 1;
                shared.update(|p| p.recorded += 1);
            }
            Err(why) => {
                tracing::warn!("index {index} discarded: {why}");
                let ev = CampaignEvent::Discarded {
                    index,
                    reason: why.to_string(),
                    stamp_ns: paul_common::now_ns(),
                };
                file.write_event(&ev).map_err(write_err)?;
                shared.update(|p| p.failures += 1);
            }
        }
        let left = plan.request.samples - plan.done.len() as u64;
        shared.update(|p| {
            if retried {
                p.retries += 1;
            }
            let handled = (p.recorded + p.failures).saturating_sub(plan.done.len() as u64);
            p.rig_s = rig_ms_now / 1000.0;
            p.wall_s = started.elapsed().as_secs_f64();
            p.samples_per_rig_hour = if p.rig_s > 0.0 {
                measured_this_run as f64 / (p.rig_s / 3600.0)
            } else {
                0.0
            };
            p.eta_s = (handled > 0)
                .then(|| p.wall_s / handled as f64 * left.saturating_sub(handled) as f64);
        });
        shared.publish().await;
    }
    Ok(())
}

/// Rig time of this run so far, ms: the simulator's clock for truth poses
/// (the newest seen, also by a settle that has just read them all), wall
/// time times the time scale otherwise.
fn rig_now_ms(rig: &mut Rig, started: Instant, first: f64) -> f64 {
    match (rig.pose_source, rig.latest_rig_ms()) {
        (paul_common::msg::PoseSource::Truth, Some(b)) => b - first,
        _ => started.elapsed().as_secs_f64() * 1000.0 * rig.time_scale,
    }
}

async fn set(rig: &mut Rig, plan: &Plan, times: &[f64]) -> Result<(), Abort> {
    let _ = plan;
    rig.command(&ValveCommand::Set {
        times_ms: times.to_vec(),
    })
    .await
    .map(|_| ())
}

/// Waits for the pose stamped after `after_ns` to settle.
async fn settle(
    rig: &mut Rig,
    plan: &Plan,
    after_ns: u64,
) -> Result<Result<Settled, Unsettled>, Abort> {
    rig.settle(plan.settle, after_ns).await
}

/// The paper's capture: the next valid pose, up to ten tries.
async fn snapshot(rig: &mut Rig, after_ns: u64) -> Result<Result<Settled, Unsettled>, Abort> {
    let params = SettleParams {
        window_ms: 0.0,
        threshold_mm: f64::INFINITY,
        timeout_ms: f64::INFINITY,
        min_poses: 1,
    };
    let mut settler = Settler::new(params);
    for _ in 0..PAPER_CAPTURE_TRIES {
        let obs = rig.next_pose(after_ns).await?;
        if let Some(decided) = settler.push(obs) {
            return Ok(decided);
        }
    }
    Ok(Err(settler.give_up()))
}

/// Link failures in a row that one step may meet before the campaign gives up.
const LINK_RETRIES: u32 = 5;

/// Vents until empty, again after a link failure (at most [`LINK_RETRIES`] times).
async fn back_to_zero(rig: &mut Rig) -> Result<(), Abort> {
    let mut failures = 0;
    loop {
        match rig.vent_empty().await {
            Err(Abort::Link(why)) if failures < LINK_RETRIES => {
                failures += 1;
                tracing::warn!("venting: {why}; venting again");
                rig.sleep_wall(std::time::Duration::from_millis(500))
                    .await?;
            }
            other => return other,
        }
    }
}

/// [`measure_one`], measured again from zero when the link to the bench
/// failed during a command (its outcome unknown), at most [`LINK_RETRIES`]
/// times in a row.
async fn measure_again_on_link(
    rig: &mut Rig,
    plan: &Plan,
    times: &[f64],
    index: u64,
) -> Result<(Result<Settled, Unsettled>, bool), Abort> {
    let mut failures = 0;
    loop {
        let why = match measure_one(rig, plan, times).await {
            Err(Abort::Link(why)) => why,
            other => return other,
        };
        failures += 1;
        if failures > LINK_RETRIES {
            return Err(Abort::Link(format!(
                "{why} ({failures} times in a row at index {index})"
            )));
        }
        tracing::warn!("index {index}: {why}; back to zero and measured again");
        rig.sleep_wall(std::time::Duration::from_millis(500))
            .await?;
        back_to_zero(rig).await?;
    }
}

/// Measures one time vector: `(result, whether it was retried)`.
async fn measure_one(
    rig: &mut Rig,
    plan: &Plan,
    times: &[f64],
) -> Result<(Result<Settled, Unsettled>, bool), Abort> {
    let channels = times.len();
    match plan.request.protocol {
        Protocol::Ours => {
            set(rig, plan, times).await?;
            let mut result = settle(rig, plan, paul_common::now_ns()).await?;
            let retried = result.is_err();
            // Not settled: once more; not seen: what a person would try.
            if let Err(e) = &result {
                if !matches!(e, Unsettled::NoValidPose { .. }) {
                    result = settle(rig, plan, paul_common::now_ns()).await?;
                }
            }
            if let Err(Unsettled::NoValidPose { .. }) = result {
                result = unseen(rig, plan, times).await?;
            }
            // Back to zero, and on to the next sample without waiting for the
            // arm to stop swinging at rest: its swing dies out during the next
            // fill (the bladders are empty, so no air remembers it), and the
            // next pose is settled from the stream all the same.
            rig.vent_empty().await?;
            Ok((result, retried))
        }
        Protocol::Paper => {
            set(rig, plan, times).await?;
            rig.sleep_rig_ms(PAPER_CAPTURE_PAUSE_MS).await?;
            let mut result = snapshot(rig, paul_common::now_ns()).await?;
            let retried = result.is_err();
            if retried {
                result = snapshot(rig, paul_common::now_ns()).await?;
            }
            rig.command(&ValveCommand::VentAll).await?;
            rig.sleep_rig_ms(PAPER_EXHAUST_MS).await?;
            // The gateway's state back to zero (nothing left to exhaust).
            set(rig, plan, &vec![0.0; channels]).await?;
            rig.sleep_rig_ms(PAPER_REST_PAUSE_MS).await?;
            Ok((result, retried))
        }
    }
}

/// What a person would try when the cameras see no beacon (each known
/// within [`paul_rig::settle::NO_POSE_MS`] of rig time): the LEDs at full
/// brightness and the next frames, then the index measured once more from
/// zero. [`Unsettled::Unseen`] when none of it helps.
async fn unseen(
    rig: &mut Rig,
    plan: &Plan,
    times: &[f64],
) -> Result<Result<Settled, Unsettled>, Abort> {
    tracing::warn!("no valid pose: the LEDs at full brightness, and the next frames");
    rig.command(&ValveCommand::Led { rgb: [255; 3] }).await?;
    if let Ok(settled) = settle(rig, plan, paul_common::now_ns()).await? {
        return Ok(Ok(settled));
    }
    tracing::warn!("still no valid pose: measured once more from zero");
    back_to_zero(rig).await?;
    set(rig, plan, times).await?;
    Ok(match settle(rig, plan, paul_common::now_ns()).await? {
        Err(Unsettled::NoValidPose { seen }) => Err(Unsettled::Unseen { seen }),
        other => other,
    })
}

fn build_sample(plan: &Plan, index: u64, times: &[f64], s: &Settled) -> DatasetSample {
    let t_max = plan.request.t_max_ms;
    DatasetSample {
        rig: plan.info.rig.clone(),
        dataset: plan.info.dataset.clone(),
        index,
        stamp_ns: s.stamp_ns,
        t_max_ms: t_max,
        times_pct: times.iter().map(|t| 100.0 * t / t_max).collect(),
        position_mm: s.position_mm,
        quaternion_wxyz: s.quaternion_wxyz,
        euler_zyx_deg: s.euler_zyx_deg,
        spheres_mm: s.spheres,
        reprojection_px: s.reprojection_px,
        settle_ms: s.settle_ms,
        meta: plan.meta.clone(),
        source: plan.info.source,
    }
}

/// The next of the solver's suggestions, asking for a round of them (at
/// most what is left to do from `index` on) when none is left.
async fn next_suggested(
    rig: &mut Rig,
    plan: &Plan,
    index: u64,
    suggested: &mut VecDeque<Vec<f64>>,
) -> Result<Vec<f64>, Abort> {
    if suggested.is_empty() {
        let to_do = (index..plan.request.samples)
            .filter(|i| !plan.done.contains(i))
            .count() as u64;
        let count = to_do.clamp(1, ADAPTIVE_ROUND) as usize;
        for t in rig.suggest(count, plan.rules.t_max_ms).await? {
            let t = within_rules(&plan.rules, &t).map_err(|e| {
                Abort::Refused(format!(
                    "the solver suggested times this rig does not allow ({e})"
                ))
            })?;
            suggested.push_back(t);
        }
    }
    suggested
        .pop_front()
        .ok_or_else(|| Abort::Refused("the solver suggested no times".into()))
}
