//! What a message type needs to be recorded: a schema name, a JSON Schema and
//! a stamp. The schemas are derived from the types themselves (`schemars`,
//! draft 2020-12, the fields' doc comments as descriptions), so they cannot
//! drift from what is written; the suite checks instances against them with
//! Python's `jsonschema` (`tests/tests/system/schemas.rs`). The project's own
//! (`paul.DatasetSample`, `paul.ValveState`) are here; Foxglove's shapes are
//! in [`super::foxglove`].

use serde::Serialize;
use serde_json::Value;

use crate::msg::{DatasetSample, ValveState};

/// A message that can go on an MCAP channel with message encoding `json` and
/// schema encoding `jsonschema`.
pub trait JsonMessage: Serialize {
    /// The schema name readers match on, e.g. `paul.DatasetSample`.
    const SCHEMA_NAME: &'static str;
    /// A JSON Schema (draft 2020-12) describing the serialised form.
    fn json_schema() -> Value;
    /// Nanoseconds since the Unix epoch of the instant the message describes;
    /// the MCAP publish time.
    fn stamp_ns(&self) -> u64;
}

/// Schema name of the dataset channel.
pub const DATASET_SAMPLE_SCHEMA: &str = "paul.DatasetSample";
/// Schema name of valve state channels.
pub const VALVE_STATE_SCHEMA: &str = "paul.ValveState";

/// The JSON Schema of `T` as derived from the type, titled `name`.
pub fn derived_schema<T: schemars::JsonSchema>(name: &str) -> Value {
    let mut schema = serde_json::to_value(schemars::schema_for!(T)).unwrap_or_default();
    schema["title"] = Value::from(name);
    schema
}

impl JsonMessage for DatasetSample {
    const SCHEMA_NAME: &'static str = DATASET_SAMPLE_SCHEMA;

    fn json_schema() -> Value {
        derived_schema::<Self>(DATASET_SAMPLE_SCHEMA)
    }

    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl JsonMessage for ValveState {
    const SCHEMA_NAME: &'static str = VALVE_STATE_SCHEMA;

    fn json_schema() -> Value {
        derived_schema::<Self>(VALVE_STATE_SCHEMA)
    }

    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{SampleMeta, SampleSource, Spheres};

    pub(crate) fn sample() -> DatasetSample {
        DatasetSample {
            rig: "sim".into(),
            dataset: "d1".into(),
            index: 3,
            stamp_ns: 1_700_000_000_000_000_000,
            t_max_ms: 1000.0,
            times_pct: vec![10.0, 0.0, 20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 55.5],
            position_mm: [1.0, 2.0, -390.0],
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            euler_zyx_deg: [0.0, 0.0, 0.0],
            spheres_mm: Spheres {
                green: [1.0, 2.0, -390.0],
                red: [11.0, 2.0, -390.0],
                blue: [1.0, 12.0, -390.0],
            },
            reprojection_px: 0.3,
            settle_ms: 850.0,
            meta: SampleMeta {
                pressure_bar: 1.2,
                temperature_c: 21.0,
                payload_g: 0.0,
            },
            source: SampleSource::Generated,
        }
    }

    #[test]
    fn the_schemas_describe_every_field_the_types_write() {
        let schema = DatasetSample::json_schema();
        assert_eq!(schema["title"], DATASET_SAMPLE_SCHEMA);
        assert_eq!(
            schema["$schema"],
            "https://json-schema.org/draft/2020-12/schema"
        );
        let value = serde_json::to_value(sample()).unwrap();
        let props = schema["properties"].as_object().unwrap();
        let fields = value.as_object().unwrap();
        assert_eq!(
            props.keys().collect::<Vec<_>>(),
            fields.keys().collect::<Vec<_>>()
        );
        let required: Vec<_> = schema["required"].as_array().unwrap().iter().collect();
        assert!(
            !required.contains(&&Value::from("source")),
            "source may be absent"
        );
        let state = ValveState::json_schema();
        assert_eq!(state["title"], VALVE_STATE_SCHEMA);
        assert!(state["properties"]["hold"].is_object());
    }
}
