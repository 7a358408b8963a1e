//! Handling of host frames: sequence bookkeeping, checks that may refuse a
//! message (`Nak`), then its effect.

use paul_protocol::{BenchMsg, ChannelMode, FaultCode, Frame, HostMsg, Limits, NakReason};

use crate::controller::{Command, Controller};
use crate::seq::{Reply, Verdict};

impl Controller {
    /// Handles one decoded host frame received at `now_ms`. Any valid frame
    /// feeds the heartbeat watchdog. Every frame gets one `Ack` or `Nak`
    /// (a resend gets the same answer again and is not executed twice; a
    /// frame older than recent ones gets `Nak(Stale)`), queued before any
    /// further message it causes.
    pub fn on_frame(&mut self, frame: Frame<HostMsg>, now_ms: u32) {
        self.last_rx_ms = Some(now_ms);
        let Frame { seq, msg } = frame;
        if let HostMsg::Hello { protocol, .. } = msg {
            self.seq.reset();
            let reply = if protocol == paul_protocol::PROTOCOL_VERSION {
                Reply::Ack
            } else {
                Reply::Nak(NakReason::ProtocolMismatch)
            };
            self.answer(seq, reply);
            self.seq.record(seq, reply);
            self.send(self.hello_reply());
            return;
        }
        match self.seq.classify(seq) {
            Verdict::Resend(reply) => self.answer(seq, reply),
            Verdict::Stale => self.answer(seq, Reply::Nak(NakReason::Stale)),
            Verdict::Fresh => {
                let reply = match self.check(&msg) {
                    Ok(()) => Reply::Ack,
                    Err(reason) => Reply::Nak(reason),
                };
                self.seq.record(seq, reply);
                self.answer(seq, reply);
                match reply {
                    Reply::Ack => self.apply(seq, msg),
                    Reply::Nak(NakReason::BudgetExceeded) => {
                        if let HostMsg::TimedCommand { channel, .. } = msg {
                            self.send(BenchMsg::Fault {
                                code: FaultCode::BudgetRefused,
                                channel: Some(channel),
                            });
                        }
                    }
                    Reply::Nak(_) => {}
                }
            }
        }
    }

    fn answer(&mut self, seq: u16, reply: Reply) {
        self.send(match reply {
            Reply::Ack => BenchMsg::Ack { seq },
            Reply::Nak(reason) => BenchMsg::Nak { seq, reason },
        });
    }

    /// Whether `msg` may be executed now.
    fn check(&self, msg: &HostMsg) -> Result<(), NakReason> {
        match *msg {
            HostMsg::TimedCommand {
                channel,
                mode,
                duration_ms,
            } => {
                if channel >= self.channels {
                    return Err(NakReason::BadChannel);
                }
                if duration_ms == 0 {
                    return Err(NakReason::BadDuration);
                }
                if self.latched.is_some() {
                    return Err(NakReason::Latched);
                }
                if self.queue.len() == crate::controller::COMMAND_QUEUE_LEN {
                    return Err(NakReason::QueueFull);
                }
                if mode == ChannelMode::Inflate && !self.inflation_fits(channel, duration_ms) {
                    return Err(NakReason::BudgetExceeded);
                }
                Ok(())
            }
            HostMsg::Rearm if self.estop => Err(NakReason::EStopActive),
            HostMsg::SetLimits(ref limits) => self.check_limits(limits),
            _ => Ok(()),
        }
    }

    /// Whether inflating `channel` for `ms` more, after every inflation
    /// already running or queued on it, stays within its budget. Queued
    /// exhausts are not counted, so the check errs on the safe side.
    fn inflation_fits(&self, channel: u8, ms: u16) -> bool {
        let c = usize::from(channel);
        let pending: u32 = self
            .active
            .iter()
            .flatten()
            .copied()
            .chain(self.queue.iter())
            .filter(|cmd| cmd.channel == channel && cmd.mode == ChannelMode::Inflate)
            .map(|cmd| u32::from(cmd.duration_ms - cmd.elapsed_ms))
            .sum();
        let per = self.fills.per_ms_eq();
        let budget = u32::from(self.limits.budget_ms[c]) * per;
        self.fills.units(c) + (pending + u32::from(ms)) * per <= budget
    }

    fn check_limits(&self, limits: &Limits) -> Result<(), NakReason> {
        limits.validate().map_err(|_| NakReason::BadLimits)?;
        if self.active.iter().any(Option::is_some) || !self.queue.is_empty() {
            return Err(NakReason::Busy);
        }
        let fills = self.fills.rescaled(limits.deflation_milli);
        let per = fills.per_ms_eq();
        let below = (0..usize::from(self.channels))
            .any(|c| fills.units(c) > u32::from(limits.budget_ms[c]) * per);
        if below {
            return Err(NakReason::BadLimits);
        }
        Ok(())
    }

    /// Executes an accepted message.
    fn apply(&mut self, seq: u16, msg: HostMsg) {
        match msg {
            HostMsg::Hello { .. } | HostMsg::Heartbeat => {}
            HostMsg::TimedCommand {
                channel,
                mode,
                duration_ms,
            } => {
                let cmd = Command {
                    seq,
                    channel,
                    mode,
                    duration_ms,
                    elapsed_ms: 0,
                };
                // `check` made sure there is room.
                let _ = self.queue.push(cmd);
                self.start_queued();
            }
            HostMsg::VentAll => self.vent_all(paul_protocol::Outcome::Vented),
            HostMsg::EStop => self.trip(FaultCode::HostEStop, None),
            HostMsg::Rearm => self.latched = None,
            HostMsg::Led { r, g, b } => self.led = [r, g, b],
            HostMsg::SetLimits(limits) => {
                self.fills = self.fills.rescaled(limits.deflation_milli);
                self.limits = limits;
            }
            HostMsg::RequestState => self.send(BenchMsg::State(self.state())),
        }
    }
}
