//! What a message type needs to be recorded: a schema name, a JSON Schema and
//! a stamp. The project's own schemas (`paul.DatasetSample`, `paul.ValveState`)
//! live here; Foxglove's are in [`super::foxglove`].

use serde::Serialize;
use serde_json::{json, Value};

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

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn numbers(len: usize, description: &str) -> Value {
    json!({
        "type": "array", "items": { "type": "number" },
        "minItems": len, "maxItems": len, "description": description
    })
}

fn stamp() -> Value {
    json!({ "type": "integer", "minimum": 0,
            "description": "ns since the Unix epoch, wall clock, of the instant described" })
}

impl JsonMessage for DatasetSample {
    const SCHEMA_NAME: &'static str = DATASET_SAMPLE_SCHEMA;

    fn json_schema() -> Value {
        let vec3 = |d: &str| numbers(3, d);
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": DATASET_SAMPLE_SCHEMA,
            "description": "One inflation-time vector and the beacon pose it produced (DESIGN §8, §11)",
            "type": "object",
            "properties": {
                "rig": { "type": "string", "description": "rig id" },
                "dataset": { "type": "string", "description": "dataset id" },
                "index": { "type": "integer", "minimum": 0, "description": "sample index in the dataset" },
                "stamp_ns": stamp(),
                "t_max_ms": number("longest inflation time, ms"),
                "times_pct": {
                    "type": "array", "items": { "type": "number" },
                    "description": "inflation time per channel, percent of t_max_ms"
                },
                "position_mm": vec3("tip (green sphere) position in the rig frame, mm"),
                "quaternion_wxyz": numbers(4, "tip orientation, unit quaternion [w, x, y, z]"),
                "euler_zyx_deg": vec3("tip orientation, intrinsic Z-Y-X Euler angles [yaw, pitch, roll], degrees"),
                "spheres_mm": {
                    "type": "object",
                    "description": "beacon sphere centres in the rig frame, mm",
                    "properties": {
                        "green": vec3("green sphere centre, mm"),
                        "red": vec3("red sphere centre, mm"),
                        "blue": vec3("blue sphere centre, mm")
                    },
                    "required": ["green", "red", "blue"]
                },
                "reprojection_px": number("mean reprojection error, px"),
                "settle_ms": number("time waited for the arm to settle, ms"),
                "meta": {
                    "type": "object",
                    "properties": {
                        "pressure_bar": number("line pressure, bar"),
                        "temperature_c": number("temperature, °C"),
                        "payload_g": number("payload at the tip, g")
                    },
                    "required": ["pressure_bar", "temperature_c", "payload_g"]
                },
                "source": {
                    "type": "string", "enum": ["camera", "generated", "truth"],
                    "description": "camera-measured, generated from the simulator, or measured on the simulated rig with the simulator's truth as the pose; absent means camera"
                }
            },
            "required": ["rig", "dataset", "index", "stamp_ns", "t_max_ms", "times_pct",
                         "position_mm", "quaternion_wxyz", "euler_zyx_deg", "spheres_mm",
                         "reprojection_px", "settle_ms", "meta"]
        })
    }

    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl JsonMessage for ValveState {
    const SCHEMA_NAME: &'static str = VALVE_STATE_SCHEMA;

    fn json_schema() -> Value {
        json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": VALVE_STATE_SCHEMA,
            "description": "What the valve board is doing (DESIGN §11)",
            "type": "object",
            "properties": {
                "stamp_ns": stamp(),
                "connected": { "type": "boolean", "description": "whether the board answers" },
                "latched_fault": { "type": "string", "description": "the latched fault, if any" },
                "channels": {
                    "type": "array",
                    "items": {
                        "type": "object",
                        "properties": {
                            "mode": { "type": "string", "enum": ["inflate", "hold", "exhaust"] },
                            "fill_ms": number("estimated fill, ms-equivalents of inflation"),
                            "budget_left_ms": number("inflation left before the budget, ms-equivalents")
                        },
                        "required": ["mode", "fill_ms", "budget_left_ms"]
                    }
                },
                "times_ms": { "type": "array", "items": number("inflation time the arm is at, ms") },
                "port": { "type": "string", "description": "the serial port the gateway drives" },
                "problem": { "type": "string", "description": "why the link is not ready" },
                "faults": { "type": "array", "items": { "type": "string" }, "description": "recent bench faults, newest last" },
                "bench": {
                    "type": "object",
                    "description": "the bench's own counters",
                    "properties": {
                        "uptime_ms": number("bench uptime, ms"),
                        "queued": number("timed commands waiting on the bench"),
                        "estop_input": { "type": "boolean", "description": "the e-stop input is asserted" },
                        "rx_corrupt": number("corrupt frames the bench received"),
                        "rx_dropped": number("frames the bench dropped"),
                        "tx_dropped": number("frames the bench could not send")
                    }
                },
                "link": {
                    "type": "object",
                    "description": "the gateway's link counters",
                    "properties": {
                        "resends": number("frames resent"),
                        "rx_corrupt": number("corrupt frames received"),
                        "inferred_completions": number("completions inferred from a state"),
                        "handshakes": number("handshakes completed"),
                        "reconnects": number("times the port was re-opened")
                    }
                }
            },
            "required": ["stamp_ns", "connected", "channels"]
        })
    }

    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

/// Checks `value` against the subset of JSON Schema the schemas here use
/// (`type`, `properties`, `required`, `items`, `enum`, `minItems`, `maxItems`,
/// `minimum`, `maximum`), and that it has no property the schema does not
/// describe. Returns the JSON path of the first violation.
#[cfg(test)]
pub(crate) fn check_conforms(schema: &Value, value: &Value, at: &str) -> Result<(), String> {
    let fail = |what: &str| Err(format!("{at}: {what} (value {value})"));
    let ty = schema["type"].as_str().unwrap_or("any");
    let type_ok = match ty {
        "object" => value.is_object(),
        "array" => value.is_array(),
        "string" => value.is_string(),
        "number" => value.is_number(),
        "integer" => value.is_u64() || value.is_i64(),
        "boolean" => value.is_boolean(),
        _ => true,
    };
    if !type_ok {
        return fail(&format!("not of type {ty}"));
    }
    if let Some(allowed) = schema["enum"].as_array() {
        if !allowed.contains(value) {
            return fail("not one of the enum values");
        }
    }
    if let (Some(min), Some(v)) = (schema["minimum"].as_f64(), value.as_f64()) {
        if v < min {
            return fail("below minimum");
        }
    }
    if let (Some(max), Some(v)) = (schema["maximum"].as_f64(), value.as_f64()) {
        if v > max {
            return fail("above maximum");
        }
    }
    if let Some(items) = value.as_array() {
        let len = items.len() as u64;
        if schema["minItems"].as_u64().is_some_and(|m| len < m)
            || schema["maxItems"].as_u64().is_some_and(|m| len > m)
        {
            return fail("wrong number of items");
        }
        for (i, item) in items.iter().enumerate() {
            check_conforms(&schema["items"], item, &format!("{at}[{i}]"))?;
        }
    }
    if let Some(fields) = value.as_object() {
        let props = schema["properties"].as_object();
        for (key, v) in fields {
            match props.and_then(|p| p.get(key)) {
                Some(sub) => check_conforms(sub, v, &format!("{at}.{key}"))?,
                None => return fail(&format!("property `{key}` is not in the schema")),
            }
        }
        for req in schema["required"].as_array().into_iter().flatten() {
            let req = req.as_str().unwrap_or_default();
            if !fields.contains_key(req) {
                return fail(&format!("required property `{req}` is missing"));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{ChannelMode, ChannelState, SampleMeta, SampleSource, Spheres};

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
    fn dataset_sample_conforms_to_its_schema() {
        let schema = DatasetSample::json_schema();
        assert_eq!(schema["title"], DATASET_SAMPLE_SCHEMA);
        let value = serde_json::to_value(sample()).unwrap();
        check_conforms(&schema, &value, "$").unwrap();
        // Every field of the type is described: nothing serialised is unknown
        // to the schema, and nothing required is missing from the type.
        let props = schema["properties"].as_object().unwrap();
        let fields = value.as_object().unwrap();
        assert_eq!(
            props.keys().collect::<Vec<_>>(),
            fields.keys().collect::<Vec<_>>()
        );
    }

    #[test]
    fn schema_check_catches_a_wrong_type() {
        let mut value = serde_json::to_value(sample()).unwrap();
        value["meta"]["payload_g"] = json!("heavy");
        let err = check_conforms(&DatasetSample::json_schema(), &value, "$").unwrap_err();
        assert!(
            err.starts_with("$.meta.payload_g: not of type number"),
            "{err}"
        );
    }

    #[test]
    fn valve_state_conforms_to_its_schema() {
        let state = ValveState {
            stamp_ns: 12,
            connected: true,
            latched_fault: Some("heartbeat lost".into()),
            channels: vec![ChannelState {
                mode: ChannelMode::Exhaust,
                fill_ms: 50.0,
                budget_left_ms: 950.0,
            }],
            ..Default::default()
        };
        let schema = ValveState::json_schema();
        assert_eq!(schema["title"], VALVE_STATE_SCHEMA);
        check_conforms(&schema, &serde_json::to_value(&state).unwrap(), "$").unwrap();
        assert_eq!(state.stamp_ns(), 12);
    }
}
