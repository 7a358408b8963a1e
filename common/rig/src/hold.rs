//! The hold on the valves from the holder's side: one driver at a time.
//!
//! A tool that drives the valves for a while (a campaign, the motion service)
//! takes the gateway's hold under its name with [`Hold::take`] before it
//! moves anything, and sends its commands as that holder
//! ([`crate::Rig::holder`]); while it holds the valves, the gateway refuses
//! actuation from anyone else with `busy`. The hold is a lease: the guard
//! renews it every third of the lease in a task of its own, and gives it
//! back on [`Hold::release`] or, best-effort, when dropped. A holder that
//! dies stops renewing, and the valves are free once the lease has run out.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use paul_common::msg::{ErrorKind, ValveCommand, ValveReply, ValveRequest, HOLD_LEASE_MS};
use paul_common::query::{query, QueryError};
use paul_common::Keys;
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// The lease a hold is taken with unless told otherwise.
pub const LEASE: Duration = Duration::from_millis(HOLD_LEASE_MS as u64);

/// Longest the gateway may take to answer a hold or a release.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(5);

/// Why the hold could not be taken.
#[derive(Debug, Clone, PartialEq)]
pub enum HoldError {
    /// Another tool holds the valves: the gateway's sentence, naming it.
    Busy(String),
    /// The gateway did not answer (not running, or unreachable).
    NoGateway(String),
    /// The gateway refused for another reason.
    Refused { kind: ErrorKind, detail: String },
}

impl std::fmt::Display for HoldError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HoldError::Busy(why) | HoldError::NoGateway(why) => f.write_str(why),
            HoldError::Refused { kind, detail } => write!(f, "{kind}: {detail}"),
        }
    }
}

impl std::error::Error for HoldError {}

impl HoldError {
    /// The error kind to pass on to whoever asked (`busy`, `unavailable`, ...).
    pub fn kind(&self) -> ErrorKind {
        match self {
            HoldError::Busy(_) => ErrorKind::Busy,
            HoldError::NoGateway(_) => ErrorKind::Unavailable,
            HoldError::Refused { kind, .. } => *kind,
        }
    }
}

impl From<QueryError> for HoldError {
    fn from(e: QueryError) -> Self {
        match e {
            QueryError::Refused { reply, .. } if reply.error == ErrorKind::Busy => {
                HoldError::Busy(reply.detail)
            }
            QueryError::Refused { reply, .. } => HoldError::Refused {
                kind: reply.error,
                detail: reply.detail,
            },
            other => HoldError::NoGateway(other.to_string()),
        }
    }
}

/// One hold request (`hold` or `release`) to the gateway.
async fn ask(
    session: &zenoh::Session,
    key: &str,
    holder: &str,
    command: ValveCommand,
) -> Result<ValveReply, HoldError> {
    let req = ValveRequest::new(command, Some(holder));
    Ok(query::<ValveReply>(session, key, &req, ANSWER_TIMEOUT).await?)
}

/// The held valves: renewed while it lives, released at its end.
pub struct Hold {
    session: zenoh::Session,
    key: String,
    holder: String,
    /// Tells the renewing task to stop (after its renewal in flight).
    stop: watch::Sender<bool>,
    renewer: Option<JoinHandle<()>>,
    /// Why the hold was lost, when a renewal was refused.
    lost: Arc<Mutex<Option<String>>>,
}

impl Hold {
    /// Takes the hold as `holder` (e.g. `campaign c-3`), `what` saying what
    /// it does for the refusal others get (e.g. `uniform campaign, 1200
    /// samples`), with the default [`LEASE`]. Refused with the gateway's
    /// sentence while another tool holds the valves.
    pub async fn take(
        session: &zenoh::Session,
        keys: &Keys,
        holder: &str,
        what: &str,
    ) -> Result<Hold, HoldError> {
        Self::take_lease(session, keys, holder, what, LEASE).await
    }

    /// [`Hold::take`] with a lease of its own (500 ms to 30 s).
    pub async fn take_lease(
        session: &zenoh::Session,
        keys: &Keys,
        holder: &str,
        what: &str,
        lease: Duration,
    ) -> Result<Hold, HoldError> {
        let key = keys.valves_command();
        let hold = ValveCommand::Hold {
            what: what.to_string(),
            lease_ms: Some(lease.as_secs_f64() * 1e3),
        };
        ask(session, &key, holder, hold.clone()).await?;
        tracing::info!(holder, what, "holding the valves");
        let (stop, stopped) = watch::channel(false);
        let lost = Arc::new(Mutex::new(None));
        let renewer = tokio::spawn(renew(
            session.clone(),
            key.clone(),
            holder.to_string(),
            hold,
            lease / 3,
            stopped,
            lost.clone(),
        ));
        Ok(Hold {
            session: session.clone(),
            key,
            holder: holder.to_string(),
            stop,
            renewer: Some(renewer),
            lost,
        })
    }

    /// The name the hold was taken under (the `holder` of every command).
    pub fn holder(&self) -> &str {
        &self.holder
    }

    /// Why the hold was lost, if a renewal was refused (the lease ran out
    /// while the gateway was out of reach, and another tool took it).
    pub fn lost(&self) -> Option<String> {
        self.lost
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone()
    }

    /// Stops renewing and gives the hold back; a failure is logged (the
    /// lease runs out by itself).
    pub async fn release(mut self) {
        let _ = self.stop.send(true);
        if let Some(renewer) = self.renewer.take() {
            let _ = renewer.await;
        }
        release(&self.session, &self.key, &self.holder).await;
    }
}

impl Drop for Hold {
    /// Stops renewing and, best-effort, releases (in a task, when there is
    /// a runtime to run it; otherwise the lease runs out).
    fn drop(&mut self) {
        let Some(renewer) = self.renewer.take() else {
            return; // released
        };
        let _ = self.stop.send(true);
        let Ok(rt) = tokio::runtime::Handle::try_current() else {
            renewer.abort();
            return;
        };
        let (session, key, holder) = (
            self.session.clone(),
            std::mem::take(&mut self.key),
            std::mem::take(&mut self.holder),
        );
        rt.spawn(async move {
            let _ = renewer.await;
            release(&session, &key, &holder).await;
        });
    }
}

async fn release(session: &zenoh::Session, key: &str, holder: &str) {
    match ask(session, key, holder, ValveCommand::Release).await {
        Ok(_) => tracing::info!(holder, "released the valves"),
        Err(e) => tracing::warn!(
            holder,
            "cannot release the valves ({e}); the lease runs out"
        ),
    }
}

/// Renews the hold every `every` until told to stop; a renewal in flight
/// finishes first, so a release never overtakes it.
async fn renew(
    session: zenoh::Session,
    key: String,
    holder: String,
    hold: ValveCommand,
    every: Duration,
    mut stop: watch::Receiver<bool>,
    lost: Arc<Mutex<Option<String>>>,
) {
    let mut tick = tokio::time::interval(every);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await; // the first tick is now: just taken
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = stop.wait_for(|s| *s) => return,
        }
        match ask(&session, &key, &holder, hold.clone()).await {
            Ok(_) => {
                let mut l = lost.lock().unwrap_or_else(PoisonError::into_inner);
                if l.take().is_some() {
                    tracing::info!(holder, "holding the valves again");
                }
            }
            Err(HoldError::Busy(why)) => {
                tracing::error!(holder, "lost the hold on the valves: {why}");
                *lost.lock().unwrap_or_else(PoisonError::into_inner) = Some(why);
            }
            Err(e) => tracing::warn!(holder, "cannot renew the hold on the valves: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::msg::ErrorReply;
    use std::time::Instant;

    /// A session of its own: loopback, no scouting.
    async fn session() -> zenoh::Session {
        let mut c = zenoh::Config::default();
        c.insert_json5("listen/endpoints", r#"["tcp/127.0.0.1:0"]"#)
            .unwrap();
        c.insert_json5("scouting/multicast/enabled", "false")
            .unwrap();
        zenoh::open(c).await.unwrap()
    }

    /// A gateway that answers every hold request (recording it), refusing
    /// the holder `other` as busy.
    async fn gateway(
        session: &zenoh::Session,
        keys: &Keys,
    ) -> (
        zenoh::query::Queryable<()>,
        Arc<Mutex<Vec<(ValveRequest, Instant)>>>,
    ) {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let log = seen.clone();
        let q = session
            .declare_queryable(keys.valves_command())
            .callback(move |query| {
                let body = query.payload().map(|p| p.to_bytes().into_owned());
                let req: ValveRequest = serde_json::from_slice(&body.unwrap_or_default()).unwrap();
                let busy = req.holder.as_deref() == Some("other");
                log.lock().unwrap().push((req, Instant::now()));
                let key = query.key_expr().clone();
                tokio::spawn(async move {
                    if busy {
                        let e =
                            ErrorReply::new(ErrorKind::Busy, "the valves are held by campaign c-1");
                        query
                            .reply_err(serde_json::to_vec(&e).unwrap())
                            .await
                            .unwrap();
                    } else {
                        let r = serde_json::to_vec(&ValveReply {
                            ok: true,
                            state: Default::default(),
                            steps: Vec::new(),
                        })
                        .unwrap();
                        query.reply(key, r).await.unwrap();
                    }
                });
            })
            .await
            .unwrap();
        (q, seen)
    }

    fn ops(seen: &Mutex<Vec<(ValveRequest, Instant)>>) -> Vec<String> {
        seen.lock()
            .unwrap()
            .iter()
            .map(|(r, _)| {
                let op = match &r.command {
                    ValveCommand::Hold { .. } => "hold",
                    ValveCommand::Release => "release",
                    _ => "other",
                };
                format!("{op} {}", r.holder.as_deref().unwrap_or("-"))
            })
            .collect()
    }

    async fn until(what: &str, mut f: impl FnMut() -> bool) {
        let deadline = Instant::now() + Duration::from_secs(5);
        while !f() {
            assert!(Instant::now() < deadline, "no {what} within 5 s");
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_guard_takes_renews_and_releases() {
        let s = session().await;
        let keys = Keys::new(format!("holdtest{}", std::process::id()));
        let (_gw, seen) = gateway(&s, &keys).await;
        let lease = Duration::from_millis(600);
        let hold = Hold::take_lease(
            &s,
            &keys,
            "campaign c-9",
            "uniform campaign, 3 samples",
            lease,
        )
        .await
        .unwrap();
        assert_eq!(hold.holder(), "campaign c-9");
        {
            let first = &seen.lock().unwrap()[0].0;
            assert_eq!(
                serde_json::to_string(first).unwrap(),
                r#"{"op":"hold","what":"uniform campaign, 3 samples","lease_ms":600.0,"holder":"campaign c-9"}"#
            );
        }
        // Renewed every third of the lease.
        until("two renewals", || seen.lock().unwrap().len() >= 3).await;
        let gaps: Vec<Duration> = {
            let v = seen.lock().unwrap();
            v.windows(2).map(|w| w[1].1 - w[0].1).collect()
        };
        assert!(
            gaps.iter()
                .all(|g| *g >= Duration::from_millis(150) && *g < lease),
            "{gaps:?}"
        );
        assert_eq!(hold.lost(), None);
        hold.release().await;
        let after = ops(&seen);
        assert_eq!(
            after.last().map(String::as_str),
            Some("release campaign c-9")
        );
        assert!(
            after[..after.len() - 1]
                .iter()
                .all(|o| o == "hold campaign c-9"),
            "{after:?}"
        );
        // Nothing renews after the release (two renewal periods).
        tokio::time::sleep(lease * 2 / 3).await;
        assert_eq!(ops(&seen).len(), after.len());

        // Dropped: released all the same.
        seen.lock().unwrap().clear();
        let hold = Hold::take(&s, &keys, "motion", "move").await.unwrap();
        drop(hold);
        until("a release on drop", || {
            ops(&seen).contains(&"release motion".to_string())
        })
        .await;

        // Refused: the gateway's sentence, as busy.
        let e = Hold::take(&s, &keys, "other", "").await.err().unwrap();
        assert_eq!(
            e,
            HoldError::Busy("the valves are held by campaign c-1".into())
        );
        assert_eq!(e.kind(), ErrorKind::Busy);
        assert_eq!(e.to_string(), "the valves are held by campaign c-1");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn no_gateway_is_said_so() {
        let s = session().await;
        let keys = Keys::new(format!("holdnone{}", std::process::id()));
        let e = Hold::take(&s, &keys, "motion", "").await.err().unwrap();
        assert!(matches!(e, HoldError::NoGateway(_)), "{e:?}");
        assert_eq!(e.kind(), ErrorKind::Unavailable);
    }
}
