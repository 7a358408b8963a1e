//! Command scheduling and valve accounting: starting queued commands under
//! the one-inflation rule (unless the limits let bladders fill together),
//! advancing running ones by one millisecond,
//! completions, venting and fault latching.

use paul_protocol::{BenchMsg, ChannelMode, Completion, FaultCode, Outcome, MAX_CHANNELS};

use crate::controller::{Command, Controller};

impl Controller {
    /// Accounts one millisecond of the current outputs: fills change, running
    /// commands count down, finished ones complete and go to `Hold`.
    pub(crate) fn advance_channels(&mut self) {
        for c in 0..MAX_CHANNELS {
            match self.mode(c) {
                ChannelMode::Inflate => {
                    let per = self.fills.per_ms_eq();
                    let budget = u32::from(self.limits.budget_ms[c]) * per;
                    if self.fills.units(c) + per > budget {
                        // Unreachable while the admission check holds; the
                        // last line of defence if the estimate was wrong.
                        self.trip(FaultCode::BudgetOverrun, Some(c as u8));
                        continue;
                    }
                    self.fills.inflate_1ms(c);
                }
                ChannelMode::Exhaust => self.fills.exhaust_1ms(c),
                ChannelMode::Hold => {}
            }
            if let Some(cmd) = &mut self.active[c] {
                cmd.elapsed_ms += 1;
                if cmd.elapsed_ms == cmd.duration_ms {
                    self.finish(c, Outcome::Done);
                    self.rest[c] = ChannelMode::Hold;
                }
            }
        }
    }

    /// Starts every queued command that may start now, in queue order: a
    /// channel runs one command at a time (in the order they came), and only
    /// one channel inflates at a time (inflations in the order they came),
    /// unless [`paul_protocol::Limits::fill_together`] lets every channel's
    /// inflation run at once.
    pub(crate) fn start_queued(&mut self) {
        if self.latched.is_some() {
            return;
        }
        let together = self.limits.fill_together;
        let mut inflating = self
            .active
            .iter()
            .flatten()
            .any(|cmd| cmd.mode == ChannelMode::Inflate);
        let mut blocked = [false; MAX_CHANNELS];
        let mut i = 0;
        while let Some(cmd) = self.queue.get(i) {
            let c = usize::from(cmd.channel);
            let is_inflate = cmd.mode == ChannelMode::Inflate;
            let can_start =
                !blocked[c] && self.active[c].is_none() && !(is_inflate && inflating && !together);
            if can_start {
                self.queue.remove(i);
                self.active[c] = Some(cmd);
            } else {
                i += 1;
            }
            blocked[c] = true;
            inflating |= is_inflate;
        }
    }

    /// Ends channel `c`'s running command with `outcome` and reports it.
    fn finish(&mut self, c: usize, outcome: Outcome) {
        if let Some(cmd) = self.active[c].take() {
            self.complete(cmd, outcome);
        }
    }

    fn complete(&mut self, cmd: Command, outcome: Outcome) {
        let c = usize::from(cmd.channel);
        self.send(BenchMsg::Completion(Completion {
            seq: cmd.seq,
            channel: cmd.channel,
            mode: cmd.mode,
            requested_ms: cmd.duration_ms,
            actual_ms: cmd.elapsed_ms,
            fill: self.fills.report(c),
            outcome,
        }));
    }

    /// Aborts every running and queued command with `outcome` and exhausts
    /// every channel until commanded otherwise.
    pub(crate) fn vent_all(&mut self, outcome: Outcome) {
        for c in 0..MAX_CHANNELS {
            self.finish(c, outcome);
        }
        while let Some(cmd) = self.queue.remove(0) {
            self.complete(cmd, outcome);
        }
        for c in 0..usize::from(self.channels) {
            self.rest[c] = ChannelMode::Exhaust;
        }
    }

    /// Raises a fault: reports it, and if it latches, vents everything and
    /// latches it (the first latched fault is kept until `Rearm`).
    pub(crate) fn trip(&mut self, code: FaultCode, channel: Option<u8>) {
        self.send(BenchMsg::Fault { code, channel });
        if code.latches() {
            if self.latched.is_none() {
                self.latched = Some(code);
            }
            self.vent_all(Outcome::Faulted(code));
        }
    }
}
