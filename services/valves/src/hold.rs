//! The hold on the valves: one driver at a time.
//!
//! A tool that drives the valves for a while (a campaign, the motion service)
//! takes the hold under its name; while it lasts, every request that actuates
//! or changes the beacon (`inflate`, `exhaust`, `set`, `vent_all`, `led`) from
//! anyone else is refused with a sentence naming the holder, what it does and
//! how long it has held the valves. `rearm` always passes, and so does the
//! e-stop (`<ns>/valves/estop`, which never comes through here).
//!
//! The hold is a lease: it lapses unless its holder renews it (takes it again)
//! within `lease`, so a holder that dies frees the valves by itself.
//!
//! Plain and deterministic: the time is passed in (a monotonic [`Instant`]
//! for the lease, the wall clock in ns for [`ValveHold::since_ns`]).

use std::time::{Duration, Instant};

use paul_common::msg::{ValveCommand, ValveHold};

/// The current holder.
#[derive(Debug, Clone, PartialEq)]
struct Held {
    holder: String,
    what: String,
    /// When it was taken: monotonic, and on the wall clock (ns).
    since: Instant,
    since_ns: u64,
    /// When it lapses unless renewed.
    expires: Instant,
}

/// What [`Hold::take`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Taken {
    /// The valves were free: a new hold.
    New,
    /// The same holder renewed its hold.
    Renewed,
}

/// The hold on the valves, free or held.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Hold {
    current: Option<Held>,
}

impl Hold {
    /// A free hold.
    pub fn new() -> Self {
        Self::default()
    }

    /// The live holder at `now` (a lapsed hold counts as free).
    fn live(&self, now: Instant) -> Option<&Held> {
        self.current.as_ref().filter(|h| now < h.expires)
    }

    /// Takes the hold for `holder`, or renews it (`what`, when not empty,
    /// replaces what it said before). Refused while someone else holds it.
    pub fn take(
        &mut self,
        holder: &str,
        what: &str,
        lease: Duration,
        now: Instant,
        wall_ns: u64,
    ) -> Result<Taken, String> {
        match self.live(now) {
            Some(h) if h.holder != holder => Err(refusal(h, now)),
            Some(_) => {
                if let Some(h) = self.current.as_mut() {
                    h.expires = now + lease;
                    if !what.is_empty() {
                        h.what = what.to_string();
                    }
                }
                Ok(Taken::Renewed)
            }
            None => {
                self.current = Some(Held {
                    holder: holder.to_string(),
                    what: what.to_string(),
                    since: now,
                    since_ns: wall_ns,
                    expires: now + lease,
                });
                Ok(Taken::New)
            }
        }
    }

    /// Gives the hold back: only its holder may. Releasing a free hold is no
    /// error; `Ok(true)` when a hold ended.
    pub fn release(&mut self, holder: &str, now: Instant) -> Result<bool, String> {
        match self.live(now) {
            Some(h) if h.holder != holder => Err(format!(
                "cannot release: the valves are held by {} (not by {holder:?})",
                h.holder
            )),
            Some(_) => {
                self.current = None;
                Ok(true)
            }
            None => {
                self.current = None;
                Ok(false)
            }
        }
    }

    /// Drops a hold that has lapsed by `now`; returns its holder.
    pub fn expire(&mut self, now: Instant) -> Option<String> {
        match &self.current {
            Some(h) if now >= h.expires => self.current.take().map(|h| h.holder),
            _ => None,
        }
    }

    /// When the current hold lapses unless renewed.
    pub fn expires_at(&self) -> Option<Instant> {
        self.current.as_ref().map(|h| h.expires)
    }

    /// Whether `holder` may send `op` at `now`: while someone holds the
    /// valves, anything that actuates or changes the beacon from anyone else
    /// is refused with a sentence naming the holder. `rearm`, `hold` and
    /// `release` are not judged here ([`Hold::take`], [`Hold::release`]).
    pub fn check(
        &self,
        holder: Option<&str>,
        op: &ValveCommand,
        now: Instant,
    ) -> Result<(), String> {
        let actuates = match op {
            ValveCommand::Inflate { .. }
            | ValveCommand::Exhaust { .. }
            | ValveCommand::Set { .. }
            | ValveCommand::VentAll
            | ValveCommand::Led { .. } => true,
            ValveCommand::Rearm | ValveCommand::Hold { .. } | ValveCommand::Release => false,
        };
        match self.live(now) {
            Some(h) if actuates && holder != Some(h.holder.as_str()) => Err(refusal(h, now)),
            _ => Ok(()),
        }
    }

    /// The hold as published in the valve state, `None` when free.
    pub fn state(&self, now: Instant) -> Option<ValveHold> {
        self.live(now).map(|h| ValveHold {
            holder: h.holder.clone(),
            what: h.what.clone(),
            since_ns: h.since_ns,
            expires_in_ms: h.expires.saturating_duration_since(now).as_secs_f64() * 1e3,
        })
    }
}

/// How long ago, in words: `12 s`, `0.4 s`, `3 min 5 s`.
fn ago(d: Duration) -> String {
    let s = d.as_secs_f64();
    if s < 10.0 {
        format!("{s:.1} s")
    } else if s < 120.0 {
        format!("{s:.0} s")
    } else {
        format!("{} min {} s", d.as_secs() / 60, d.as_secs() % 60)
    }
}

/// The sentence a refused request gets.
fn refusal(h: &Held, now: Instant) -> String {
    let what = if h.what.is_empty() {
        String::new()
    } else {
        format!(" ({})", h.what)
    };
    let stop = if h.holder.starts_with("campaign") {
        " (paulctl campaign stop)"
    } else {
        ""
    };
    format!(
        "the valves are held by {}{what} since {}; wait for it to end, or stop it{stop}",
        h.holder,
        ago(now.saturating_duration_since(h.since)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    const LEASE: Duration = Duration::from_millis(3000);

    fn set() -> ValveCommand {
        ValveCommand::Set {
            times_ms: vec![100.0; 9],
        }
    }

    fn ms(t0: Instant, ms: u64) -> Instant {
        t0 + Duration::from_millis(ms)
    }

    #[test]
    fn free_valves_let_everyone_through() {
        let hold = Hold::new();
        let t0 = Instant::now();
        assert_eq!(hold.check(None, &set(), t0), Ok(()));
        assert_eq!(hold.check(Some("x"), &ValveCommand::VentAll, t0), Ok(()));
        assert_eq!(hold.state(t0), None);
        assert_eq!(hold.expires_at(), None);
    }

    #[test]
    fn take_renew_and_refuse_another() {
        let mut hold = Hold::new();
        let t0 = Instant::now();
        assert_eq!(
            hold.take(
                "campaign c-3",
                "uniform campaign, 1200 samples",
                LEASE,
                t0,
                77
            ),
            Ok(Taken::New)
        );
        // Renewing keeps the start, moves the expiry.
        assert_eq!(
            hold.take("campaign c-3", "", LEASE, ms(t0, 2000), 99),
            Ok(Taken::Renewed)
        );
        let s = hold.state(ms(t0, 2000)).unwrap();
        assert_eq!(s.holder, "campaign c-3");
        assert_eq!(s.what, "uniform campaign, 1200 samples");
        assert_eq!(s.since_ns, 77);
        assert!((s.expires_in_ms - 3000.0).abs() < 1e-6, "{s:?}");
        assert_eq!(hold.expires_at(), Some(ms(t0, 5000)));
        // Someone else is refused, with who, what and for how long.
        let why = hold
            .take("motion", "move", LEASE, ms(t0, 4000), 0)
            .unwrap_err();
        assert_eq!(
            why,
            "the valves are held by campaign c-3 (uniform campaign, 1200 samples) since 4.0 s; \
             wait for it to end, or stop it (paulctl campaign stop)"
        );
    }

    #[test]
    fn only_the_holder_actuates_and_rearm_always_passes() {
        let mut hold = Hold::new();
        let t0 = Instant::now();
        hold.take("motion", "move to [1, 2, 3]", LEASE, t0, 0)
            .unwrap();
        let at = ms(t0, 1500);
        let actuation = [
            ValveCommand::Inflate {
                channel: 0,
                ms: 10.0,
            },
            ValveCommand::Exhaust {
                channel: 0,
                ms: 10.0,
            },
            set(),
            ValveCommand::VentAll,
            ValveCommand::Led { rgb: [1, 2, 3] },
        ];
        for op in &actuation {
            assert_eq!(hold.check(Some("motion"), op, at), Ok(()), "{op:?}");
            for other in [None, Some("campaign c-1"), Some("Motion")] {
                let why = hold.check(other, op, at).unwrap_err();
                assert!(
                    why.starts_with(
                        "the valves are held by motion (move to [1, 2, 3]) since 1.5 s"
                    ),
                    "{why}"
                );
                assert!(!why.contains("paulctl campaign"), "{why}");
            }
        }
        assert_eq!(hold.check(None, &ValveCommand::Rearm, at), Ok(()));
        assert_eq!(hold.check(Some("x"), &ValveCommand::Rearm, at), Ok(()));
    }

    #[test]
    fn release_only_by_the_holder_and_a_free_hold_is_no_error() {
        let mut hold = Hold::new();
        let t0 = Instant::now();
        assert_eq!(hold.release("anyone", t0), Ok(false));
        hold.take("campaign c-1", "", LEASE, t0, 0).unwrap();
        let why = hold.release("motion", ms(t0, 10)).unwrap_err();
        assert!(why.contains("held by campaign c-1"), "{why}");
        assert!(hold.state(ms(t0, 10)).is_some());
        assert_eq!(hold.release("campaign c-1", ms(t0, 20)), Ok(true));
        assert_eq!(hold.state(ms(t0, 20)), None);
        assert_eq!(hold.check(None, &set(), ms(t0, 20)), Ok(()));
        // Free again: someone else may take it.
        assert_eq!(
            hold.take("motion", "", LEASE, ms(t0, 30), 0),
            Ok(Taken::New)
        );
    }

    #[test]
    fn a_hold_not_renewed_lapses() {
        let mut hold = Hold::new();
        let t0 = Instant::now();
        hold.take("campaign c-2", "", LEASE, t0, 0).unwrap();
        assert!(hold.check(None, &set(), ms(t0, 2999)).is_err());
        assert_eq!(hold.expire(ms(t0, 2999)), None);
        // Lapsed: free for everyone even before `expire` runs...
        assert_eq!(hold.check(None, &set(), ms(t0, 3000)), Ok(()));
        assert_eq!(hold.state(ms(t0, 3000)), None);
        // ... and `expire` drops it, once.
        assert_eq!(hold.expire(ms(t0, 3000)), Some("campaign c-2".into()));
        assert_eq!(hold.expire(ms(t0, 3001)), None);
        assert_eq!(hold.expires_at(), None);
        // A lapsed hold taken again by its holder starts anew; by another too.
        hold.take("campaign c-2", "", LEASE, t0, 0).unwrap();
        assert_eq!(
            hold.take("motion", "", LEASE, ms(t0, 3500), 0),
            Ok(Taken::New)
        );
        assert_eq!(hold.state(ms(t0, 3500)).unwrap().holder, "motion");
        // The lapsed holder releasing is refused (someone else holds it now).
        assert!(hold.release("campaign c-2", ms(t0, 3600)).is_err());
    }

    #[test]
    fn long_holds_read_in_minutes() {
        assert_eq!(ago(Duration::from_millis(400)), "0.4 s");
        assert_eq!(ago(Duration::from_secs(12)), "12 s");
        assert_eq!(ago(Duration::from_secs(185)), "3 min 5 s");
    }
}
