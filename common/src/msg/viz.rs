//! The live viewer's own shapes: what `paul-viz` tells Foxglove of the rig's
//! health on `<ns>/viz/health` (JSON), and what a test client reports back.

use serde::{Deserialize, Serialize};

/// `<ns>/viz/health` (a Foxglove topic, not a zenoh key): who is alive.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct VizHealth {
    pub stamp_ns: u64,
    /// Services with a liveliness token.
    pub alive: Vec<String>,
    /// Expected services without one.
    pub down: Vec<String>,
    /// Streams with no message for two seconds.
    pub quiet: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn viz_health_round_trips() {
        let text =
            r#"{"stamp_ns":5,"alive":["sim"],"down":["camera"],"quiet":["paul/beacon/pose"]}"#;
        let h: VizHealth = serde_json::from_str(text).unwrap();
        assert_eq!(h.down, ["camera"]);
        assert_eq!(serde_json::to_string(&h).unwrap(), text);
    }
}
