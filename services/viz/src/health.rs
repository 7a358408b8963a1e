//! What the viewer says about the rig's health: which expected services have
//! no liveliness token, and which streams went quiet. Plain: fed liveliness
//! changes and message times, asked for the status line to show.

use std::collections::{BTreeMap, BTreeSet};

use paul_common::msg::VizHealth;

/// A stream is quiet when nothing came for this long, ns.
pub const QUIET_NS: u64 = 2_000_000_000;

/// Follows the rig's services and streams.
#[derive(Debug, Clone)]
pub struct Health {
    expected: Vec<String>,
    /// Live instances per service.
    alive: BTreeMap<String, BTreeSet<String>>,
    /// When each watched stream last had a message (None: never).
    streams: BTreeMap<String, Option<u64>>,
    started_ns: u64,
}

impl Health {
    /// Watches `expected` services and `streams` (topic names), from `now_ns`.
    pub fn new(expected: Vec<String>, streams: Vec<String>, now_ns: u64) -> Self {
        Self {
            expected,
            alive: BTreeMap::new(),
            streams: streams.into_iter().map(|s| (s, None)).collect(),
            started_ns: now_ns,
        }
    }

    /// A liveliness token of `service`/`instance` appeared (`up`) or went.
    pub fn liveliness(&mut self, service: &str, instance: &str, up: bool) {
        let set = self.alive.entry(service.to_owned()).or_default();
        if up {
            set.insert(instance.to_owned());
        } else {
            set.remove(instance);
        }
    }

    /// A message came on `stream` at `now_ns`.
    pub fn seen(&mut self, stream: &str, now_ns: u64) {
        if let Some(t) = self.streams.get_mut(stream) {
            *t = Some(now_ns);
        }
    }

    /// Expected services with no live instance.
    pub fn down(&self) -> Vec<String> {
        self.expected
            .iter()
            .filter(|s| self.alive.get(*s).is_none_or(|i| i.is_empty()))
            .cloned()
            .collect()
    }

    /// Watched streams with nothing for [`QUIET_NS`] (counted from the start
    /// for a stream never seen).
    pub fn quiet(&self, now_ns: u64) -> Vec<String> {
        self.streams
            .iter()
            .filter(|(_, t)| now_ns.saturating_sub(t.unwrap_or(self.started_ns)) >= QUIET_NS)
            .map(|(s, _)| s.clone())
            .collect()
    }

    /// The whole picture at `now_ns`.
    pub fn report(&self, now_ns: u64) -> VizHealth {
        VizHealth {
            stamp_ns: now_ns,
            alive: self
                .alive
                .iter()
                .filter(|(_, i)| !i.is_empty())
                .map(|(s, _)| s.clone())
                .collect(),
            down: self.down(),
            quiet: self.quiet(now_ns),
        }
    }
}

/// The status line for a report: `None` when all is well.
pub fn status_line(report: &VizHealth) -> Option<String> {
    let mut parts = Vec::new();
    if !report.down.is_empty() {
        parts.push(format!("down: {}", report.down.join(", ")));
    }
    if !report.quiet.is_empty() {
        parts.push(format!("no data: {}", report.quiet.join(", ")));
    }
    (!parts.is_empty()).then(|| parts.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn health() -> Health {
        Health::new(
            vec!["sim".into(), "camera".into()],
            vec!["paul/sim/truth".into()],
            0,
        )
    }

    #[test]
    fn a_service_is_down_until_an_instance_is_alive() {
        let mut h = health();
        assert_eq!(h.down(), ["sim", "camera"]);
        h.liveliness("camera", "cam0", true);
        h.liveliness("camera", "cam1", true);
        h.liveliness("sim", "host", true);
        assert!(h.down().is_empty());
        h.liveliness("camera", "cam0", false);
        assert!(h.down().is_empty(), "cam1 still up");
        h.liveliness("camera", "cam1", false);
        assert_eq!(h.down(), ["camera"]);
        assert_eq!(h.report(1).alive, ["sim"]);
    }

    #[test]
    fn a_stream_goes_quiet() {
        let mut h = health();
        assert!(h.quiet(QUIET_NS - 1).is_empty(), "grace at start");
        assert_eq!(h.quiet(QUIET_NS), ["paul/sim/truth"]);
        h.seen("paul/sim/truth", QUIET_NS);
        h.seen("paul/other", QUIET_NS);
        assert!(h.quiet(QUIET_NS + 1).is_empty());
        assert_eq!(h.quiet(3 * QUIET_NS), ["paul/sim/truth"]);
    }

    #[test]
    fn the_status_names_what_is_wrong() {
        let mut h = health();
        let line = status_line(&h.report(QUIET_NS)).unwrap();
        assert_eq!(line, "down: sim, camera; no data: paul/sim/truth");
        h.liveliness("camera", "a", true);
        h.liveliness("sim", "a", true);
        h.seen("paul/sim/truth", QUIET_NS);
        assert_eq!(status_line(&h.report(QUIET_NS)), None);
    }
}
