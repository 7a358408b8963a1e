//! The gateway's end of the wire protocol, as a plain state machine with no
//! I/O: bytes in, bytes out, events, a millisecond clock passed in.
//!
//! - handshake: `Hello` → `HelloReply` (protocol version and channel count
//!   checked), `SetLimits` from the rig config, `RequestState`, then ready;
//! - stop-and-wait: one acknowledged frame in flight at a time, resent with
//!   the same sequence number until acked (the bench answers a resend again
//!   without running it twice, and refuses as stale a frame older than a
//!   newer one, so nothing may overtake a frame that may need resending);
//! - heartbeats when the line is otherwise quiet;
//! - completions of timed commands, and when one is lost on a noisy line, a
//!   completion inferred from a later `State` (the channel back in `Hold`);
//! - silence from the bench for `silence_ms` means the link is dead.

use std::collections::{BTreeMap, VecDeque};

use paul_protocol::{
    encode, BenchMsg, ChannelMode, Completion, Decoder, FaultCode, Fill, HostMsg, Limits,
    NakReason, Outcome, State, Version, MAX_ENCODED_LEN, PROTOCOL_VERSION,
};

/// Ties a frame to whoever asked for it.
pub type Token = u64;

/// Timing of the link.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// Channels the rig config expects the bench to drive.
    pub channels: u8,
    /// The limits the gateway puts in force at every handshake.
    pub limits: Limits,
    /// A heartbeat when nothing was sent for this long, ms.
    pub heartbeat_ms: u64,
    /// Resend an unacknowledged frame after this long, ms.
    pub ack_timeout_ms: u64,
    /// Give up on a frame after this many resends.
    pub max_resends: u32,
    /// Resend `Hello` this often until a `HelloReply` comes, ms.
    pub hello_retry_ms: u64,
    /// No valid frame from the bench for this long: the link is dead, ms.
    pub silence_ms: u64,
    /// How long past its expected end a timed command may go without a
    /// completion before the gateway asks for a `State` to infer it, ms.
    pub completion_grace_ms: u64,
    /// Give up on a completion this long past the expected end, ms.
    pub completion_timeout_ms: u64,
}

impl LinkConfig {
    /// Defaults for a 9-channel bench with `limits`.
    pub fn new(channels: u8, limits: Limits, heartbeat_ms: u64) -> Self {
        LinkConfig {
            channels,
            limits,
            heartbeat_ms,
            ack_timeout_ms: 25,
            max_resends: 20,
            hello_retry_ms: 250,
            silence_ms: 1000,
            completion_grace_ms: 25,
            completion_timeout_ms: 10_000,
        }
    }
}

/// Something the executor needs to know.
#[derive(Debug, Clone, PartialEq)]
pub enum LinkEvent {
    /// The frame for `token` was acknowledged.
    Acked(Token),
    /// The bench refused the frame for `token`; nothing was done.
    Refused(Token, NakReason),
    /// The timed command for `token` ended; `true` when the bench's own
    /// completion was lost and this one was inferred from a `State`.
    Completed(Token, Completion, bool),
    /// The frame or command for `token` is lost (no ack, link down, bench
    /// reset); its effect is unknown.
    Lost(Token, String),
    /// The handshake finished: commands may be sent.
    Ready,
    /// The link went down (or the bench rebooted): everything pending was
    /// reported `Lost`.
    Down(String),
    /// The bench reported a fault.
    Fault(FaultCode, Option<u8>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    /// No port.
    Down,
    /// Waiting for `HelloReply`.
    Hello,
    /// Waiting for the `SetLimits` ack.
    Limits,
    /// Waiting for the first `State`.
    Sync,
    Ready,
}

#[derive(Debug, Clone, Copy)]
struct Inflight {
    seq: u16,
    msg: HostMsg,
    token: Option<Token>,
    last_sent: u64,
    resends: u32,
}

#[derive(Debug, Clone, Copy)]
struct Running {
    token: Token,
    channel: u8,
    mode: ChannelMode,
    duration_ms: u16,
    acked_at: u64,
}

/// What the gateway knows of the bench.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BenchView {
    /// A port is open and the handshake is done.
    pub ready: bool,
    /// A port is open.
    pub open: bool,
    /// The latest `State` (fills updated by completions since).
    pub state: Option<State>,
    /// The limits in force on the bench.
    pub limits: Option<Limits>,
    pub firmware: Option<Version>,
    pub bench_channels: u8,
    /// Why the link is not ready, when it is not.
    pub problem: Option<String>,
    /// Recent faults, newest last.
    pub faults: VecDeque<String>,
    /// Frames resent.
    pub resends: u64,
    /// Corrupt frames received.
    pub rx_corrupt: u64,
    /// Completions inferred from a `State` (the bench's was lost).
    pub inferred_completions: u64,
    /// Handshakes completed.
    pub handshakes: u64,
}

impl BenchView {
    /// Fill of channel `c`, ms-eq.
    pub fn fill_ms(&self, c: usize) -> f64 {
        self.state
            .map(|s| f64::from(s.channels[c].fill.as_ms_f32()))
            .unwrap_or(0.0)
    }

    fn note_fault(&mut self, text: String) {
        if self.faults.len() >= 8 {
            self.faults.pop_front();
        }
        self.faults.push_back(text);
    }
}

/// The gateway's protocol state machine.
pub struct Link {
    cfg: LinkConfig,
    phase: Phase,
    next_seq: u16,
    inflight: Option<Inflight>,
    queue: VecDeque<(HostMsg, Option<Token>)>,
    running: BTreeMap<u16, Running>,
    decoder: Decoder<BenchMsg>,
    tx: Vec<u8>,
    events: VecDeque<LinkEvent>,
    last_tx: u64,
    last_rx: u64,
    last_state_rx: u64,
    last_state_ask: u64,
    phase_since: u64,
    hello_at: u64,
    view: BenchView,
}

impl Link {
    /// A link whose frames start at sequence number `first_seq` (pick it at
    /// random, so a restarted gateway does not take a stale answer for its own).
    pub fn new(cfg: LinkConfig, first_seq: u16) -> Self {
        Link {
            cfg,
            phase: Phase::Down,
            next_seq: first_seq,
            inflight: None,
            queue: VecDeque::new(),
            running: BTreeMap::new(),
            decoder: Decoder::new(),
            tx: Vec::new(),
            events: VecDeque::new(),
            last_tx: 0,
            last_rx: 0,
            last_state_rx: 0,
            last_state_ask: 0,
            phase_since: 0,
            hello_at: 0,
            view: BenchView {
                problem: Some("not connected yet".into()),
                ..BenchView::default()
            },
        }
    }

    pub fn view(&self) -> &BenchView {
        &self.view
    }

    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// Records why the port cannot be opened (shown in the state).
    pub fn note_problem(&mut self, problem: String) {
        self.view.problem = Some(problem);
    }

    /// Whether commands may be submitted.
    pub fn is_ready(&self) -> bool {
        self.phase == Phase::Ready
    }

    /// A port was (re)opened at `now`: start the handshake.
    pub fn opened(&mut self, now: u64) {
        self.fail_all("the link was re-opened");
        self.decoder.reset();
        self.tx.clear();
        self.view.open = true;
        self.view.problem = Some("handshake in progress".into());
        self.last_rx = now;
        self.send_hello(now);
    }

    /// The port is gone: everything pending is lost.
    pub fn closed(&mut self, why: &str) {
        self.fail_all(why);
        self.phase = Phase::Down;
        self.view.ready = false;
        self.view.open = false;
        self.view.problem = Some(why.to_string());
        self.tx.clear();
        self.events.push_back(LinkEvent::Down(why.to_string()));
    }

    fn fail_all(&mut self, why: &str) {
        if let Some(f) = self.inflight.take() {
            if let Some(t) = f.token {
                self.events.push_back(LinkEvent::Lost(t, why.to_string()));
            }
        }
        for (_, t) in self.queue.drain(..) {
            if let Some(t) = t {
                self.events.push_back(LinkEvent::Lost(t, why.to_string()));
            }
        }
        for (_, r) in std::mem::take(&mut self.running) {
            self.events
                .push_back(LinkEvent::Lost(r.token, why.to_string()));
        }
    }

    fn set_phase(&mut self, p: Phase, now: u64) {
        self.phase = p;
        self.phase_since = now;
    }

    fn send_hello(&mut self, now: u64) {
        self.inflight = None;
        self.hello_at = now;
        self.set_phase(Phase::Hello, now);
        let seq = self.take_seq();
        self.write(
            &HostMsg::Hello {
                host: host_version(),
                protocol: PROTOCOL_VERSION,
            },
            seq,
            now,
        );
    }

    /// Queues a frame to be sent reliably (acknowledged, resent).
    pub fn submit(&mut self, msg: HostMsg, token: Token, now: u64) {
        self.queue.push_back((msg, Some(token)));
        self.pump(now);
    }

    /// Sends `VentAll` or `EStop` at once, ahead of anything queued. Every
    /// timed command pending is reported `Completed` with `Vented` once the
    /// bench acknowledges.
    pub fn submit_urgent(&mut self, msg: HostMsg, token: Token, now: u64) {
        if let Some(f) = self.inflight.take() {
            // Whatever it was, the vent overrides it.
            if let Some(t) = f.token {
                self.events
                    .push_back(LinkEvent::Lost(t, "superseded by a vent".into()));
            }
        }
        self.queue.push_front((msg, Some(token)));
        if self.phase == Phase::Ready {
            self.pump(now);
        }
    }

    /// Sends the next queued frame when nothing is in flight.
    fn pump(&mut self, now: u64) {
        if self.inflight.is_some() || !matches!(self.phase, Phase::Ready) {
            return;
        }
        if let Some((msg, token)) = self.queue.pop_front() {
            let seq = self.take_seq();
            self.write(&msg, seq, now);
            self.inflight = Some(Inflight {
                seq,
                msg,
                token,
                last_sent: now,
                resends: 0,
            });
        }
    }

    fn take_seq(&mut self) -> u16 {
        let s = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1);
        s
    }

    fn write(&mut self, msg: &HostMsg, seq: u16, now: u64) {
        let mut buf = [0u8; MAX_ENCODED_LEN];
        if let Ok(n) = encode(msg, seq, &mut buf) {
            self.tx.extend_from_slice(&buf[..n]);
            self.last_tx = now;
        }
    }

    /// Bytes to write to the port.
    pub fn take_tx(&mut self) -> Vec<u8> {
        std::mem::take(&mut self.tx)
    }

    /// Events since the last call.
    pub fn take_events(&mut self) -> Vec<LinkEvent> {
        self.events.drain(..).collect()
    }

    /// Bytes read from the port at `now`.
    pub fn on_bytes(&mut self, bytes: &[u8], now: u64) {
        let mut frames = Vec::new();
        for r in self.decoder.feed(bytes) {
            match r {
                Ok(f) => frames.push(f.msg),
                Err(_) => self.view.rx_corrupt += 1,
            }
        }
        for msg in frames {
            self.last_rx = now;
            self.on_msg(msg, now);
        }
    }

    fn on_msg(&mut self, msg: BenchMsg, now: u64) {
        match msg {
            BenchMsg::HelloReply {
                firmware,
                protocol,
                channels,
                limits,
            } => self.on_hello(firmware, protocol, channels, limits, now),
            BenchMsg::Ack { seq } => self.on_answer(seq, None, now),
            BenchMsg::Nak { seq, reason } => self.on_answer(seq, Some(reason), now),
            BenchMsg::Completion(c) => {
                if let Some(s) = &mut self.view.state {
                    // The bench puts a channel in Hold when its command ends,
                    // and exhausts it when the command was cut short.
                    let ch = &mut s.channels[usize::from(c.channel).min(s.channels.len() - 1)];
                    ch.fill = c.fill;
                    ch.mode = match c.outcome {
                        Outcome::Done => ChannelMode::Hold,
                        _ => ChannelMode::Exhaust,
                    };
                }
                if let Some(r) = self.running.remove(&c.seq) {
                    self.events
                        .push_back(LinkEvent::Completed(r.token, c, false));
                }
            }
            BenchMsg::State(s) => {
                let rebooted = self
                    .view
                    .state
                    .is_some_and(|old| s.uptime_ms < old.uptime_ms && old.uptime_ms < u32::MAX / 2);
                if rebooted && self.phase == Phase::Ready {
                    self.view.state = Some(s);
                    self.restart_after_reboot(now);
                    return;
                }
                self.view.state = Some(s);
                self.last_state_rx = now;
                if let Some(code) = s.latched {
                    self.resolve_latched(code);
                }
                self.infer_completions(&s, now);
                if self.phase == Phase::Sync {
                    self.set_phase(Phase::Ready, now);
                    self.view.ready = true;
                    self.view.problem = None;
                    self.view.handshakes += 1;
                    self.events.push_back(LinkEvent::Ready);
                    self.pump(now);
                }
            }
            BenchMsg::Fault { code, channel } => {
                let text = match channel {
                    Some(c) => format!("{} on channel {c}", fault_text(code)),
                    None => fault_text(code).to_string(),
                };
                self.view.note_fault(text);
                self.events.push_back(LinkEvent::Fault(code, channel));
                if code.latches() {
                    if let Some(s) = &mut self.view.state {
                        s.latched.get_or_insert(code);
                    }
                    self.resolve_latched(code);
                }
            }
        }
    }

    /// The bench rebooted under us: fail what was in flight, report it, and
    /// start the handshake again.
    fn restart_after_reboot(&mut self, now: u64) {
        self.fail_all("the bench rebooted");
        self.view.ready = false;
        self.view.note_fault("bench rebooted".into());
        self.events
            .push_back(LinkEvent::Down("the bench rebooted".into()));
        self.send_hello(now);
    }

    fn on_hello(&mut self, fw: Version, protocol: u16, channels: u8, limits: Limits, now: u64) {
        if self.phase != Phase::Hello {
            // A late answer to a resent Hello is not a reboot.
            if now.saturating_sub(self.hello_at) < 1000 {
                return;
            }
            // Unprompted: the bench rebooted. Start again.
            self.restart_after_reboot(now);
            return;
        }
        self.view.firmware = Some(fw);
        self.view.bench_channels = channels;
        self.view.limits = Some(limits);
        if protocol != PROTOCOL_VERSION {
            self.view.problem = Some(format!(
                "the bench speaks protocol {protocol}, this gateway {PROTOCOL_VERSION}: flash \
                 firmware that matches this gateway"
            ));
            return;
        }
        if channels < self.cfg.channels {
            self.view.problem = Some(format!(
                "the bench drives {channels} channels but the rig config (arm) has {}: fix \
                 [arm] or the firmware",
                self.cfg.channels
            ));
            return;
        }
        if limits == self.cfg.limits {
            self.ask_state(Phase::Sync, now);
        } else {
            self.set_phase(Phase::Limits, now);
            let seq = self.take_seq();
            let msg = HostMsg::SetLimits(self.cfg.limits);
            self.write(&msg, seq, now);
            self.inflight = Some(Inflight {
                seq,
                msg,
                token: None,
                last_sent: now,
                resends: 0,
            });
        }
    }

    fn ask_state(&mut self, phase: Phase, now: u64) {
        self.set_phase(phase, now);
        let seq = self.take_seq();
        self.write(&HostMsg::RequestState, seq, now);
        self.last_state_ask = now;
    }

    fn on_answer(&mut self, seq: u16, nak: Option<NakReason>, now: u64) {
        let Some(f) = self.inflight else { return };
        if f.seq != seq {
            return;
        }
        self.inflight = None;
        if self.phase == Phase::Limits {
            match nak {
                None => self.view.limits = Some(self.cfg.limits),
                Some(NakReason::Busy) => {
                    // Commands from before still run: try again shortly.
                    self.phase_since = now;
                    return;
                }
                Some(r) => {
                    self.view.note_fault(format!(
                        "the bench refused the rig's limits ({r:?}); its own stay in force"
                    ));
                }
            }
            self.ask_state(Phase::Sync, now);
            return;
        }
        if let Some(token) = f.token {
            match nak {
                None => {
                    self.events.push_back(LinkEvent::Acked(token));
                    match f.msg {
                        HostMsg::TimedCommand {
                            channel,
                            mode,
                            duration_ms,
                        } => {
                            self.running.insert(
                                seq,
                                Running {
                                    token,
                                    channel,
                                    mode,
                                    duration_ms,
                                    acked_at: now,
                                },
                            );
                        }
                        HostMsg::VentAll => self.resolve_vented(),
                        HostMsg::EStop => {
                            if let Some(s) = &mut self.view.state {
                                s.latched.get_or_insert(FaultCode::HostEStop);
                            }
                            self.resolve_vented();
                        }
                        HostMsg::Rearm => {
                            // The bench cleared its latch; its next State says so too.
                            if let Some(s) = &mut self.view.state {
                                s.latched = None;
                            }
                        }
                        _ => {}
                    }
                }
                Some(r) => self.events.push_back(LinkEvent::Refused(token, r)),
            }
        }
        self.pump(now);
    }

    /// After a vent, every running command ended `Vented`.
    fn resolve_vented(&mut self) {
        self.resolve_all(Outcome::Vented);
    }

    fn resolve_latched(&mut self, code: FaultCode) {
        self.resolve_all(Outcome::Faulted(code));
    }

    fn resolve_all(&mut self, outcome: Outcome) {
        for (seq, r) in std::mem::take(&mut self.running) {
            let fill = self.fill_of(r.channel);
            self.events.push_back(LinkEvent::Completed(
                r.token,
                Completion {
                    seq,
                    channel: r.channel,
                    mode: r.mode,
                    requested_ms: r.duration_ms,
                    actual_ms: 0,
                    fill,
                    outcome,
                },
                false,
            ));
        }
    }

    fn fill_of(&self, channel: u8) -> Fill {
        self.view
            .state
            .map(|s| s.channels[usize::from(channel)].fill)
            .unwrap_or_default()
    }

    /// A `State` received after a command's expected end, showing its
    /// channel back in `Hold`, means its completion was lost on the line.
    fn infer_completions(&mut self, s: &State, now: u64) {
        let grace = self.cfg.completion_grace_ms;
        let done: Vec<u16> = self
            .running
            .iter()
            .filter(|(_, r)| {
                now >= r.acked_at + u64::from(r.duration_ms) + grace
                    && s.channels[usize::from(r.channel)].mode == ChannelMode::Hold
            })
            .map(|(&seq, _)| seq)
            .collect();
        for seq in done {
            let r = self.running.remove(&seq).expect("listed above");
            self.view.inferred_completions += 1;
            self.events.push_back(LinkEvent::Completed(
                r.token,
                Completion {
                    seq,
                    channel: r.channel,
                    mode: r.mode,
                    requested_ms: r.duration_ms,
                    actual_ms: r.duration_ms,
                    fill: s.channels[usize::from(r.channel)].fill,
                    outcome: Outcome::Done,
                },
                true,
            ));
        }
    }

    /// Runs the timers at `now`. Returns `false` when the link is dead (the
    /// caller closes and re-opens the port).
    pub fn poll(&mut self, now: u64) -> bool {
        if self.phase == Phase::Down {
            return true;
        }
        if now.saturating_sub(self.last_rx) > self.cfg.silence_ms {
            return false;
        }
        let since_phase = now.saturating_sub(self.phase_since);
        match self.phase {
            Phase::Hello if since_phase >= self.cfg.hello_retry_ms => self.send_hello(now),
            Phase::Sync
                if now.saturating_sub(self.last_state_ask) >= self.cfg.ack_timeout_ms * 2 =>
            {
                self.ask_state(Phase::Sync, now)
            }
            Phase::Limits if self.inflight.is_none() && since_phase >= 100 => {
                self.on_hello_limits_retry(now)
            }
            _ => {}
        }
        if let Some(f) = &mut self.inflight {
            if now.saturating_sub(f.last_sent) >= self.cfg.ack_timeout_ms {
                if f.resends >= self.cfg.max_resends {
                    let f = self.inflight.take().expect("checked");
                    if let Some(t) = f.token {
                        self.events.push_back(LinkEvent::Lost(
                            t,
                            format!(
                                "no acknowledgement from the bench after {} resends",
                                f.resends
                            ),
                        ));
                    }
                    self.pump(now);
                } else {
                    f.resends += 1;
                    f.last_sent = now;
                    let (msg, seq) = (f.msg, f.seq);
                    self.view.resends += 1;
                    self.write(&msg, seq, now);
                }
            }
        }
        if self.phase == Phase::Ready {
            self.poll_running(now);
        }
        if self.inflight.is_none() && now.saturating_sub(self.last_tx) >= self.cfg.heartbeat_ms {
            let seq = self.take_seq();
            self.write(&HostMsg::Heartbeat, seq, now);
        }
        true
    }

    fn on_hello_limits_retry(&mut self, now: u64) {
        let seq = self.take_seq();
        let msg = HostMsg::SetLimits(self.cfg.limits);
        self.write(&msg, seq, now);
        self.phase_since = now;
        self.inflight = Some(Inflight {
            seq,
            msg,
            token: None,
            last_sent: now,
            resends: 0,
        });
    }

    /// Asks for a `State` when a completion is overdue; gives up on one far
    /// overdue.
    fn poll_running(&mut self, now: u64) {
        let grace = self.cfg.completion_grace_ms;
        let mut overdue = false;
        let mut lost = Vec::new();
        for (&seq, r) in &self.running {
            let end = r.acked_at + u64::from(r.duration_ms);
            if now >= end + self.cfg.completion_timeout_ms {
                lost.push(seq);
            } else if now >= end + grace {
                overdue = true;
            }
        }
        for seq in lost {
            let r = self.running.remove(&seq).expect("listed above");
            self.events.push_back(LinkEvent::Lost(
                r.token,
                "the bench never reported the command's end".into(),
            ));
        }
        if overdue
            && self.inflight.is_none()
            && now.saturating_sub(self.last_state_ask) >= grace
            && now.saturating_sub(self.last_state_rx) >= grace
        {
            let seq = self.take_seq();
            self.write(&HostMsg::RequestState, seq, now);
            self.last_state_ask = now;
        }
    }
}

fn host_version() -> Version {
    let num = |s: &str| s.parse::<u8>().unwrap_or(0);
    Version {
        major: num(env!("CARGO_PKG_VERSION_MAJOR")),
        minor: num(env!("CARGO_PKG_VERSION_MINOR")),
        patch: num(env!("CARGO_PKG_VERSION_PATCH")),
    }
}

/// A fault in words.
pub fn fault_text(code: FaultCode) -> &'static str {
    match code {
        FaultCode::HeartbeatTimeout => "heartbeat lost",
        FaultCode::EStopInput => "e-stop input",
        FaultCode::HostEStop => "e-stop",
        FaultCode::BudgetRefused => "budget refused",
        FaultCode::BudgetOverrun => "budget overrun",
    }
}

#[cfg(test)]
mod tests;
