//! Runs valve requests over the [`Link`]: one actuation request at a time
//! (checked by the [`Policy`] against the state at the moment it starts, then
//! its exhausts together, then its inflations one after another, or all sent
//! together when the rig file lets bladders fill together), while
//! `vent_all`, `rearm` and `led` go straight through. Plain and
//! deterministic: the caller passes the clock and collects finished jobs.

use std::collections::{BTreeMap, VecDeque};

use paul_common::msg::{ErrorKind, ErrorReply, ValveCommand, ValveStep, EMPTY_MS};
use paul_protocol::{FaultCode, HostMsg, NakReason, Outcome};

use crate::link::{fault_text, Link, LinkEvent, Token};
use crate::policy::{ChannelView, Plan, Policy, Step};

/// Identifies a request.
pub type JobId = u64;

/// How a request ended.
pub type JobResult = Result<Vec<ValveStep>, ErrorReply>;

enum Active {
    Plan {
        id: JobId,
        plan: Plan,
        waiting: BTreeMap<Token, Step>,
        next_inflation: usize,
        reports: Vec<ValveStep>,
    },
}

/// The request runner.
pub struct Executor {
    policy: Policy,
    nominal: Vec<f64>,
    queue: VecDeque<(JobId, ValveCommand)>,
    active: Option<Active>,
    frames: BTreeMap<Token, JobId>,
    next_token: Token,
    finished: Vec<(JobId, JobResult)>,
    port: String,
}

impl Executor {
    /// `port` names the serial device in error messages.
    pub fn new(policy: Policy, port: impl Into<String>) -> Self {
        let n = policy.channels();
        Executor {
            policy,
            nominal: vec![0.0; n],
            queue: VecDeque::new(),
            active: None,
            frames: BTreeMap::new(),
            next_token: 1,
            finished: Vec::new(),
            port: port.into(),
        }
    }

    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    /// The inflation times the arm is at, per channel.
    pub fn nominal(&self) -> &[f64] {
        &self.nominal
    }

    /// Whether nothing is running or waiting.
    pub fn is_idle(&self) -> bool {
        self.active.is_none() && self.queue.is_empty() && self.frames.is_empty()
    }

    /// Jobs finished since the last call.
    pub fn take_finished(&mut self) -> Vec<(JobId, JobResult)> {
        std::mem::take(&mut self.finished)
    }

    fn token(&mut self) -> Token {
        let t = self.next_token;
        self.next_token += 1;
        t
    }

    /// Takes a request.
    pub fn submit(&mut self, id: JobId, cmd: ValveCommand, link: &mut Link, now: u64) {
        match cmd {
            ValveCommand::VentAll => self.vent(Some(id), false, link, now),
            ValveCommand::Rearm => self.frame(id, HostMsg::Rearm, link, now),
            ValveCommand::Led { rgb } => self.frame(
                id,
                HostMsg::Led {
                    r: rgb[0],
                    g: rgb[1],
                    b: rgb[2],
                },
                link,
                now,
            ),
            // The service answers the hold itself; nothing for the bench.
            ValveCommand::Hold { .. } | ValveCommand::Release => self.finished.push((
                id,
                Err(ErrorReply::new(
                    ErrorKind::Internal,
                    "hold and release are the gateway's, not the bench's",
                )),
            )),
            cmd => {
                self.queue.push_back((id, cmd));
                self.start_next(link, now);
            }
        }
    }

    /// An e-stop: vents everything and latches, ahead of all else.
    pub fn estop(&mut self, link: &mut Link, now: u64) {
        self.vent(None, true, link, now);
    }

    fn frame(&mut self, id: JobId, msg: HostMsg, link: &mut Link, now: u64) {
        if !link.is_ready() {
            self.finished.push((id, Err(self.not_connected(link))));
            return;
        }
        let t = self.token();
        self.frames.insert(t, id);
        link.submit(msg, t, now);
    }

    fn vent(&mut self, id: Option<JobId>, estop: bool, link: &mut Link, now: u64) {
        let what = if estop { "an e-stop" } else { "vent_all" };
        let cut = ErrorReply::new(
            ErrorKind::Vented,
            format!("cut short by {what}: every channel is exhausting"),
        );
        if let Some(Active::Plan { id, .. }) = self.active.take() {
            self.finished.push((id, Err(cut.clone())));
        }
        for (id, _) in self.queue.drain(..) {
            self.finished.push((id, Err(cut.clone())));
        }
        self.nominal.iter_mut().for_each(|n| *n = 0.0);
        let t = self.token();
        if let Some(id) = id {
            self.frames.insert(t, id);
        }
        let msg = if estop {
            HostMsg::EStop
        } else {
            HostMsg::VentAll
        };
        if link.is_ready() {
            link.submit_urgent(msg, t, now);
        } else if let Some(id) = id {
            self.frames.remove(&t);
            self.finished.push((id, Err(self.not_connected(link))));
        } else {
            // Not connected: the bench's heartbeat watchdog has vented it (or
            // will); send the e-stop as soon as the link is back.
            link.submit_urgent(msg, t, now);
        }
    }

    fn not_connected(&self, link: &Link) -> ErrorReply {
        let why = link
            .view()
            .problem
            .clone()
            .unwrap_or_else(|| "not connected".into());
        ErrorReply::new(
            ErrorKind::Disconnected,
            format!(
                "the bench on {} is not connected ({why}); nothing was sent. The gateway \
                 reconnects by itself: check the cable and retry",
                self.port
            ),
        )
    }

    /// What the policy sees.
    pub fn views(&self, link: &Link) -> Vec<ChannelView> {
        (0..self.policy.channels())
            .map(|c| ChannelView {
                fill_ms: link.view().fill_ms(c),
                nominal_ms: self.nominal[c],
            })
            .collect()
    }

    fn start_next(&mut self, link: &mut Link, now: u64) {
        while self.active.is_none() {
            let Some((id, cmd)) = self.queue.pop_front() else {
                return;
            };
            if !link.is_ready() {
                self.finished.push((id, Err(self.not_connected(link))));
                continue;
            }
            if let Some(code) = link.view().state.and_then(|s| s.latched) {
                // An e-stop is a person's: no tool re-arms it for them.
                let kind = match code {
                    FaultCode::EStopInput | FaultCode::HostEStop => ErrorKind::Estopped,
                    _ => ErrorKind::Latched,
                };
                self.finished.push((
                    id,
                    Err(ErrorReply::new(
                        kind,
                        format!(
                            "the bench has latched a fault ({}) and is venting; nothing was \
                             sent: send {{\"op\":\"rearm\"}} first",
                            fault_text(code)
                        ),
                    )),
                ));
                continue;
            }
            let views = self.views(link);
            let planned = match cmd {
                ValveCommand::Inflate { channel, ms } => self.policy.inflate(&views, channel, ms),
                ValveCommand::Exhaust { channel, ms } => self.policy.exhaust(&views, channel, ms),
                ValveCommand::Set { ref times_ms } => self.policy.set(&views, times_ms),
                _ => unreachable!("only actuation requests are queued"),
            };
            let plan = match planned {
                Ok(p) => p,
                Err(e) => {
                    self.finished
                        .push((id, Err(ErrorReply::new(e.kind(), e.to_string()))));
                    continue;
                }
            };
            if plan.is_empty() {
                self.nominal.clone_from(&plan.nominal_after);
                self.finished.push((id, Ok(Vec::new())));
                continue;
            }
            let mut waiting = BTreeMap::new();
            for s in plan.exhausts.clone() {
                let t = self.token();
                waiting.insert(t, s);
                link.submit(timed(&s), t, now);
            }
            self.active = Some(Active::Plan {
                id,
                plan,
                waiting,
                next_inflation: 0,
                reports: Vec::new(),
            });
            self.advance(link, now);
        }
    }

    /// Starts the next inflation once nothing of the plan runs (every
    /// inflation at once if the plan inflates together); finishes the plan
    /// when all is done.
    fn advance(&mut self, link: &mut Link, now: u64) {
        let Some(Active::Plan {
            plan,
            waiting,
            next_inflation,
            ..
        }) = &mut self.active
        else {
            return;
        };
        if !waiting.is_empty() {
            return;
        }
        if *next_inflation < plan.inflations.len() {
            let n = if plan.inflate_together {
                plan.inflations.len() - *next_inflation
            } else {
                1
            };
            for &s in &plan.inflations[*next_inflation..*next_inflation + n] {
                let t = self.next_token;
                self.next_token += 1;
                waiting.insert(t, s);
                link.submit(timed(&s), t, now);
            }
            *next_inflation += n;
            return;
        }
        let Some(Active::Plan {
            id, plan, reports, ..
        }) = self.active.take()
        else {
            unreachable!("matched above");
        };
        self.nominal.clone_from(&plan.nominal_after);
        self.finished.push((id, Ok(reports)));
    }

    fn abort(&mut self, err: ErrorReply) {
        if let Some(Active::Plan { id, .. }) = self.active.take() {
            self.finished.push((id, Err(err)));
        }
    }

    /// Handles the link's events, then starts what may start.
    pub fn on_events(&mut self, events: Vec<LinkEvent>, link: &mut Link, now: u64) {
        for ev in events {
            match ev {
                LinkEvent::Acked(t) => {
                    if let Some(id) = self.frames.remove(&t) {
                        self.finished.push((id, Ok(Vec::new())));
                    }
                }
                LinkEvent::Refused(t, reason) => {
                    let err = ErrorReply::new(ErrorKind::BenchRefused, nak_text(reason));
                    if let Some(id) = self.frames.remove(&t) {
                        self.finished.push((id, Err(err)));
                    } else if self.owns(t) {
                        self.abort(err);
                    }
                }
                LinkEvent::Lost(t, why) => {
                    let err = ErrorReply::new(
                        ErrorKind::Link,
                        format!(
                            "{why}; the outcome is unknown: read <ns>/valves/state \
                             (`paulctl valves state`) before retrying"
                        ),
                    );
                    if let Some(id) = self.frames.remove(&t) {
                        self.finished.push((id, Err(err)));
                    } else if self.owns(t) {
                        self.abort(err);
                    }
                }
                LinkEvent::Completed(t, c, inferred) => {
                    if !self.owns(t) {
                        continue;
                    }
                    if c.outcome != Outcome::Done || c.actual_ms != c.requested_ms {
                        let why = match c.outcome {
                            Outcome::Faulted(code) => {
                                format!("the bench faulted ({})", fault_text(code))
                            }
                            Outcome::Vented => "the bench vented".into(),
                            Outcome::Done => format!(
                                "channel {} ran {} of {} ms",
                                c.channel, c.actual_ms, c.requested_ms
                            ),
                        };
                        self.nominal.iter_mut().for_each(|n| *n = 0.0);
                        self.abort(ErrorReply::new(
                            ErrorKind::Vented,
                            format!("{why} during the command: every channel is exhausting"),
                        ));
                        continue;
                    }
                    if let Some(Active::Plan {
                        waiting, reports, ..
                    }) = &mut self.active
                    {
                        if let Some(s) = waiting.remove(&t) {
                            reports.push(ValveStep {
                                channel: s.channel,
                                mode: s.action,
                                ms: s.ms,
                                actual_ms: c.actual_ms,
                                inferred,
                            });
                        }
                    }
                    self.advance(link, now);
                }
                LinkEvent::Fault(code, _) if code.latches() => {
                    self.nominal.iter_mut().for_each(|n| *n = 0.0);
                }
                LinkEvent::Fault(..) | LinkEvent::Ready | LinkEvent::Down(_) => {}
            }
        }
        self.resync(link);
        self.start_next(link, now);
    }

    fn owns(&self, t: Token) -> bool {
        matches!(&self.active, Some(Active::Plan { waiting, .. }) if waiting.contains_key(&t))
    }

    /// Keeps the nominal times honest when the bench emptied a bladder by
    /// itself (a vent, a watchdog, a reboot).
    fn resync(&mut self, link: &Link) {
        if self.active.is_some() {
            return;
        }
        let Some(s) = link.view().state else { return };
        if s.latched.is_some() {
            self.nominal.iter_mut().for_each(|n| *n = 0.0);
            return;
        }
        for (c, n) in self.nominal.iter_mut().enumerate() {
            if f64::from(s.channels[c].fill.as_ms_f32()) < EMPTY_MS {
                *n = 0.0;
            }
        }
    }
}

fn timed(s: &Step) -> HostMsg {
    HostMsg::TimedCommand {
        channel: s.channel,
        mode: s.action,
        duration_ms: s.ms,
    }
}

/// A refusal in words, with the fix.
pub fn nak_text(r: NakReason) -> String {
    match r {
        NakReason::Latched => "the bench has latched a fault: send {\"op\":\"rearm\"} first".into(),
        NakReason::BudgetExceeded => {
            "the bench refused: this would take the channel past its budget".into()
        }
        NakReason::QueueFull => "the bench's command queue is full: retry shortly".into(),
        NakReason::BadChannel => "the bench has no such channel".into(),
        NakReason::BadDuration => "the bench refused a zero duration".into(),
        NakReason::BadLimits => "the bench refused the limits".into(),
        NakReason::Busy => "the bench is busy: retry when its commands end".into(),
        NakReason::Stale => "the bench took the frame for a stale one: retry".into(),
        NakReason::EStopActive => "the e-stop input is still active: release it, then rearm".into(),
        NakReason::ProtocolMismatch => {
            "the bench speaks another protocol version: flash matching firmware".into()
        }
    }
}

#[cfg(test)]
mod tests;
