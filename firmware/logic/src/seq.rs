//! Host sequence-number bookkeeping: recognises resends (answered again with
//! the recorded reply, not executed twice) and stale frames.

use paul_protocol::NakReason;

/// How many recent replies are remembered for resends.
pub(crate) const HISTORY: usize = 32;

/// The answer recorded for one host frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Reply {
    Ack,
    Nak(NakReason),
}

/// What to do with an incoming sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// Newer than anything seen: execute it.
    Fresh,
    /// A resend of a recent frame: send this reply again, do nothing else.
    Resend(Reply),
    /// Older than the newest and not remembered: refuse.
    Stale,
}

pub(crate) struct SeqTracker {
    history: [Option<(u16, Reply)>; HISTORY],
    next_slot: usize,
    newest: Option<u16>,
}

impl SeqTracker {
    pub(crate) const fn new() -> Self {
        SeqTracker {
            history: [None; HISTORY],
            next_slot: 0,
            newest: None,
        }
    }

    /// Forgets everything (a new host session).
    pub(crate) fn reset(&mut self) {
        *self = SeqTracker::new();
    }

    /// Classifies `seq`. "Newer" is serial-number arithmetic: up to 32767
    /// ahead of the newest, wrapping.
    pub(crate) fn classify(&self, seq: u16) -> Verdict {
        if let Some((_, reply)) = self.history.iter().flatten().find(|(s, _)| *s == seq) {
            return Verdict::Resend(*reply);
        }
        match self.newest {
            Some(n) if (seq.wrapping_sub(n) as i16) <= 0 => Verdict::Stale,
            _ => Verdict::Fresh,
        }
    }

    /// Records the reply to a fresh frame.
    pub(crate) fn record(&mut self, seq: u16, reply: Reply) {
        self.history[self.next_slot] = Some((seq, reply));
        self.next_slot = (self.next_slot + 1) % HISTORY;
        self.newest = Some(seq);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fresh_resend_stale() {
        let mut t = SeqTracker::new();
        assert_eq!(t.classify(500), Verdict::Fresh);
        t.record(500, Reply::Ack);
        t.record(501, Reply::Nak(NakReason::QueueFull));
        assert_eq!(t.classify(500), Verdict::Resend(Reply::Ack));
        assert_eq!(
            t.classify(501),
            Verdict::Resend(Reply::Nak(NakReason::QueueFull))
        );
        assert_eq!(t.classify(499), Verdict::Stale);
        assert_eq!(t.classify(503), Verdict::Fresh);
        t.reset();
        assert_eq!(t.classify(499), Verdict::Fresh);
    }

    #[test]
    fn wraps_and_forgets_old() {
        let mut t = SeqTracker::new();
        for i in 0..(HISTORY as u16 + 1) {
            t.record((u16::MAX - 2).wrapping_add(i), Reply::Ack);
        }
        // the first one fell out of the history: now stale, not a resend
        assert_eq!(t.classify(u16::MAX - 2), Verdict::Stale);
        assert_eq!(t.classify(u16::MAX), Verdict::Resend(Reply::Ack));
        assert_eq!(t.classify(HISTORY as u16), Verdict::Fresh);
    }
}
