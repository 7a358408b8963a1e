//! The rig policy of DESIGN §6, applied before anything reaches the wire.
//!
//! Plain and deterministic: it sees what the gateway knows of each channel (the
//! bench's air estimate and the nominal inflation time the arm is at) and turns
//! a request into timed steps, or refuses it with an error that names the
//! field. The rules (paper, "Open-Loop Control"):
//! - at most `max_inflated_per_segment` (two) bladders of a segment hold air;
//! - bladders are inflated one after another, never two at once; if the rig
//!   file allows it (`safety.fill_together`), all of a request's at once;
//! - an exhaust time is multiplied by the deflation factor (1.45 at 1.2 bar);
//! - a move between two non-zero states is multiplied by the transition
//!   factor (1.2), for the silicone's hysteresis;
//! - no bladder ever holds more than the budget (1000 ms-eq).
//!
//! `inflate` and `exhaust` are the raw moves of a person at the rig: the
//! inflation time is sent as asked, the exhaust time times the deflation
//! factor. `set` moves the arm between states and applies both factors.

use paul_common::config::{ArmSection, SafetySection};
use paul_common::msg::{ErrorKind, EMPTY_MS};
use paul_common::RigConfig;
use paul_protocol::ChannelMode;

/// Longest timed step the gateway ever sends, ms (the wire carries a `u16`).
pub const MAX_STEP_MS: f64 = 60_000.0;

/// Why a request was not turned into steps. Nothing reached the wire.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyError {
    /// The request itself is wrong (a value out of range): `bad_request`.
    #[error("field `{field}`: {detail}")]
    BadField { field: String, detail: String },
    /// The request is well formed but the rig policy forbids it: `refused`.
    #[error("field `{field}`: {detail}")]
    Refused { field: String, detail: String },
}

impl PolicyError {
    fn bad(field: impl Into<String>, detail: impl Into<String>) -> Self {
        PolicyError::BadField {
            field: field.into(),
            detail: detail.into(),
        }
    }
    fn refused(field: impl Into<String>, detail: impl Into<String>) -> Self {
        PolicyError::Refused {
            field: field.into(),
            detail: detail.into(),
        }
    }
    /// The `error` kind of the reply.
    pub fn kind(&self) -> ErrorKind {
        match self {
            PolicyError::BadField { .. } => ErrorKind::BadRequest,
            PolicyError::Refused { .. } => ErrorKind::Refused,
        }
    }
}

/// What the gateway knows of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChannelView {
    /// The bench's air estimate, ms-eq.
    pub fill_ms: f64,
    /// The inflation time the arm is at, in the dataset's time space, ms
    /// (what `set` moves from). Differs from `fill_ms` after transitions.
    pub nominal_ms: f64,
}

impl ChannelView {
    /// Whether this bladder holds air.
    pub fn inflated(&self) -> bool {
        self.fill_ms >= EMPTY_MS || self.nominal_ms > 0.0
    }
}

/// One timed command for the bench.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Step {
    pub channel: u8,
    /// `Inflate` or `Exhaust` (a step never holds).
    pub action: ChannelMode,
    /// Valve time on the wire, ms (factors already applied).
    pub ms: u16,
}

/// The steps for one request, in order: every exhaust first (they may run
/// together), then the inflations, one after another (or, with
/// `inflate_together`, all sent at once for the bench to run together).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Plan {
    pub exhausts: Vec<Step>,
    pub inflations: Vec<Step>,
    /// Send the inflations together: the bladders fill at once (the rig
    /// file's `safety.fill_together`).
    pub inflate_together: bool,
    /// Nominal times after the plan, per channel.
    pub nominal_after: Vec<f64>,
    /// Projected air estimate after the plan, per channel, ms-eq.
    pub fill_after: Vec<f64>,
}

impl Plan {
    /// Every step in the order they are sent.
    pub fn steps(&self) -> impl Iterator<Item = &Step> {
        self.exhausts.iter().chain(self.inflations.iter())
    }
    /// Whether the plan moves no valve.
    pub fn is_empty(&self) -> bool {
        self.exhausts.is_empty() && self.inflations.is_empty()
    }
}

/// The rig policy's numbers: the rig file's `[arm]` and `[safety]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Policy {
    pub arm: ArmSection,
    pub safety: SafetySection,
}

impl Policy {
    /// The paper's rig: 9 channels in 3 segments, 2 inflated per segment,
    /// a 1000 ms-eq budget, deflation 1.45, transition 1.2 (the rig file's
    /// defaults; for tests).
    #[cfg(test)]
    pub(crate) fn paper() -> Self {
        Policy {
            arm: ArmSection::default(),
            safety: SafetySection::default(),
        }
    }

    pub fn from_config(rig: &RigConfig) -> Self {
        Policy {
            arm: rig.arm.clone(),
            safety: rig.safety.clone(),
        }
    }

    /// How many channels the rig has.
    pub fn channels(&self) -> usize {
        self.arm.channels()
    }

    fn segment(&self, channel: usize) -> usize {
        self.arm.segment_of(channel)
    }

    fn check_channel(&self, channel: usize) -> Result<u8, PolicyError> {
        if channel < self.channels() {
            Ok(channel as u8)
        } else {
            Err(PolicyError::bad(
                "channel",
                format!(
                    "{channel} is out of range: this rig has channels 0 to {} (c = {} * segment + bladder)",
                    self.channels() - 1,
                    self.arm.bladders_per_segment
                ),
            ))
        }
    }

    fn check_views(&self, views: &[ChannelView]) {
        debug_assert_eq!(views.len(), self.channels(), "one view per channel");
    }

    /// Inflate one channel for `ms` more milliseconds.
    pub fn inflate(
        &self,
        views: &[ChannelView],
        channel: usize,
        ms: f64,
    ) -> Result<Plan, PolicyError> {
        self.check_views(views);
        let ch = self.check_channel(channel)?;
        let wire = duration(
            "ms",
            ms,
            self.safety.budget_ms,
            "the budget (safety.budget_ms)",
        )?;
        let v = views[channel];
        let after = v.fill_ms + f64::from(wire);
        if after > self.safety.budget_ms + 1e-9 {
            return Err(PolicyError::refused(
                "ms",
                format!(
                    "inflating channel {channel} for {wire} ms would put {after:.1} ms-eq of air in it, \
                     past its budget of {} ms-eq ({:.1} ms left): ask for at most {:.0} ms",
                    self.safety.budget_ms,
                    (self.safety.budget_ms - v.fill_ms).max(0.0),
                    (self.safety.budget_ms - v.fill_ms).max(0.0).floor()
                ),
            ));
        }
        if !v.inflated() {
            self.check_segment(views, &[channel], "channel")?;
        }
        let mut plan = self.unchanged(views);
        plan.inflations.push(Step {
            channel: ch,
            action: ChannelMode::Inflate,
            ms: wire,
        });
        plan.nominal_after[channel] = v.nominal_ms + f64::from(wire);
        plan.fill_after[channel] = after;
        Ok(plan)
    }

    /// Exhaust one channel by `ms` of inflation (the valve stays open `ms` ×
    /// the deflation factor).
    pub fn exhaust(
        &self,
        views: &[ChannelView],
        channel: usize,
        ms: f64,
    ) -> Result<Plan, PolicyError> {
        self.check_views(views);
        let ch = self.check_channel(channel)?;
        let max = (MAX_STEP_MS / self.safety.deflation_factor).floor();
        duration("ms", ms, max, "the longest exhaust step")?;
        let wire = to_wire("ms", ms * self.safety.deflation_factor)?;
        let v = views[channel];
        let mut plan = self.unchanged(views);
        plan.exhausts.push(Step {
            channel: ch,
            action: ChannelMode::Exhaust,
            ms: wire,
        });
        plan.nominal_after[channel] = (v.nominal_ms - ms).max(0.0);
        plan.fill_after[channel] =
            (v.fill_ms - f64::from(wire) / self.safety.deflation_factor).max(0.0);
        Ok(plan)
    }

    /// Go from the current state to the inflation times `times_ms` (one per
    /// channel): exhausts first, then inflations one after another (with
    /// `safety.fill_together`, all together), with the deflation and
    /// transition factors applied.
    /// Every inflation millisecond counts as a full-flow one in `fill_after`,
    /// whether it runs alone or beside others.
    pub fn set(&self, views: &[ChannelView], times_ms: &[f64]) -> Result<Plan, PolicyError> {
        self.check_views(views);
        if times_ms.len() != self.channels() {
            return Err(PolicyError::bad(
                "times_ms",
                format!(
                    "expected {} values (one per channel), got {}",
                    self.channels(),
                    times_ms.len()
                ),
            ));
        }
        for (i, &t) in times_ms.iter().enumerate() {
            if !t.is_finite() || t < 0.0 {
                return Err(PolicyError::bad(
                    format!("times_ms[{i}]"),
                    format!(
                        "expected a time from 0 to {} ms, got {}",
                        self.safety.budget_ms,
                        show(t)
                    ),
                ));
            }
            if t > self.safety.budget_ms {
                return Err(PolicyError::refused(
                    format!("times_ms[{i}]"),
                    format!(
                        "{} ms is past the budget of {} ms-eq per bladder (safety.budget_ms)",
                        show(t),
                        self.safety.budget_ms
                    ),
                ));
            }
        }
        let targets: Vec<usize> = (0..self.channels())
            .filter(|&c| times_ms[c] >= EMPTY_MS)
            .collect();
        for seg in 0..self.channels().div_ceil(self.arm.bladders_per_segment) {
            let inflated: Vec<usize> = targets
                .iter()
                .copied()
                .filter(|&c| self.segment(c) == seg)
                .collect();
            if inflated.len() > self.safety.max_inflated_per_segment {
                return Err(PolicyError::refused(
                    "times_ms",
                    format!(
                        "segment {seg} would have {} inflated bladders (channels {}); at most {} per \
                         segment (safety.max_inflated_per_segment): set one of them to 0",
                        inflated.len(),
                        list(&inflated),
                        self.safety.max_inflated_per_segment
                    ),
                ));
            }
        }

        let (df, tf) = (self.safety.deflation_factor, self.safety.transition_factor);
        let mut plan = self.unchanged(views);
        for (c, (&target, v)) in times_ms.iter().zip(views).enumerate() {
            let field = || format!("times_ms[{c}]");
            let target = if target < EMPTY_MS { 0.0 } else { target };
            let (cur, fill) = (v.nominal_ms, v.fill_ms);
            let step = if target == 0.0 {
                // Back to zero: exhaust all the air there is.
                let air = fill.max(cur);
                (air >= EMPTY_MS).then_some((ChannelMode::Exhaust, air * df))
            } else if cur <= 0.0 && fill < EMPTY_MS {
                Some((ChannelMode::Inflate, target))
            } else {
                let d = target - cur;
                if d.abs() * tf < EMPTY_MS {
                    None
                } else if d > 0.0 {
                    Some((ChannelMode::Inflate, d * tf))
                } else {
                    Some((ChannelMode::Exhaust, -d * tf * df))
                }
            };
            let Some((action, ms)) = step else {
                plan.nominal_after[c] = target;
                continue;
            };
            let wire = to_wire(&field(), ms)?;
            let ch = c as u8;
            match action {
                ChannelMode::Inflate => {
                    let after = fill + f64::from(wire);
                    if after > self.safety.budget_ms + 1e-9 {
                        return Err(PolicyError::refused(
                            field(),
                            format!(
                                "reaching {target} ms from {cur} ms takes {wire} ms of inflation \
                                 (transition factor {tf}), which would put {after:.1} ms-eq of air \
                                 in channel {c}, past its budget of {} ms-eq: go through 0 or \
                                 ask for less",
                                self.safety.budget_ms
                            ),
                        ));
                    }
                    plan.fill_after[c] = after;
                    plan.inflations.push(Step {
                        channel: ch,
                        action,
                        ms: wire,
                    });
                }
                ChannelMode::Exhaust | ChannelMode::Hold => {
                    plan.fill_after[c] = (fill - f64::from(wire) / df).max(0.0);
                    plan.exhausts.push(Step {
                        channel: ch,
                        action,
                        ms: wire,
                    });
                }
            }
            plan.nominal_after[c] = target;
        }
        plan.inflate_together = self.safety.fill_together;
        Ok(plan)
    }

    /// Refuses to inflate `new` channels when their segment already has the
    /// most inflated bladders it may have.
    fn check_segment(
        &self,
        views: &[ChannelView],
        new: &[usize],
        field: &str,
    ) -> Result<(), PolicyError> {
        for &c in new {
            let seg = self.segment(c);
            let held: Vec<usize> = (0..self.channels())
                .filter(|&o| o != c && self.segment(o) == seg && views[o].inflated())
                .collect();
            if held.len() >= self.safety.max_inflated_per_segment {
                return Err(PolicyError::refused(
                    field,
                    format!(
                        "channel {c} would be inflated bladder number {} of segment {seg} (channels {} \
                         hold air); at most {} per segment (safety.max_inflated_per_segment): \
                         exhaust one of them first",
                        held.len() + 1,
                        list(&held),
                        self.safety.max_inflated_per_segment
                    ),
                ));
            }
        }
        Ok(())
    }

    fn unchanged(&self, views: &[ChannelView]) -> Plan {
        Plan {
            exhausts: Vec::new(),
            inflations: Vec::new(),
            inflate_together: false,
            nominal_after: views.iter().map(|v| v.nominal_ms).collect(),
            fill_after: views.iter().map(|v| v.fill_ms).collect(),
        }
    }
}

/// Checks a requested duration: finite, at least 1 ms once rounded, at most
/// `max`. Returns it rounded to whole ms.
fn duration(field: &str, ms: f64, max: f64, what_max: &str) -> Result<u16, PolicyError> {
    if !ms.is_finite() || ms < 0.5 || ms > max {
        let detail = format!(
            "expected a duration from 1 to {max} ms ({what_max}), got {}",
            show(ms)
        );
        return Err(if ms.is_finite() && ms > max && max > 0.0 {
            PolicyError::refused(field, detail)
        } else {
            PolicyError::bad(field, detail)
        });
    }
    to_wire(field, ms)
}

/// Rounds a valve time to whole ms for the wire.
fn to_wire(field: &str, ms: f64) -> Result<u16, PolicyError> {
    let r = ms.round();
    if !(1.0..=MAX_STEP_MS).contains(&r) {
        return Err(PolicyError::bad(
            field,
            format!("the valve time {ms:.1} ms is outside 1 to {MAX_STEP_MS} ms"),
        ));
    }
    Ok(r as u16)
}

/// A number for a message: huge ones in exponent form.
fn show(x: f64) -> String {
    if x.is_finite() && x.abs() >= 1e9 {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

fn list(cs: &[usize]) -> String {
    let v: Vec<String> = cs.iter().map(|c| c.to_string()).collect();
    v.join(", ")
}

#[cfg(test)]
mod tests;
