//! Parsing of `<ns>/valves/command` payloads into [`ValveCommand`], with
//! errors that name the field and say what was expected.
//!
//! serde's own messages for the tagged enum do not always name the field (a
//! negative channel reads "invalid value: integer `-1`, expected usize"), so
//! the JSON is walked by hand. Ranges that depend on the rig (channel count,
//! budget) are checked by [`crate::policy`].

use paul_common::msg::ValveCommand;
use serde_json::{Map, Value};

/// A request that could not be parsed; nothing reached the wire.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("field `{field}`: {detail}")]
pub struct RequestError {
    pub field: String,
    pub detail: String,
}

fn err(field: impl Into<String>, detail: impl Into<String>) -> RequestError {
    RequestError {
        field: field.into(),
        detail: detail.into(),
    }
}

/// The ops and the fields each takes.
const OPS: &[(&str, &[&str])] = &[
    ("inflate", &["channel", "ms"]),
    ("exhaust", &["channel", "ms"]),
    ("set", &["times_ms"]),
    ("vent_all", &[]),
    ("rearm", &[]),
    ("led", &["rgb"]),
];

/// Parses one request payload.
pub fn parse(payload: &[u8]) -> Result<ValveCommand, RequestError> {
    let value: Value = serde_json::from_slice(payload).map_err(|e| {
        err(
            "(body)",
            format!(
                "not valid JSON ({e}); expected e.g. {{\"op\":\"inflate\",\"channel\":0,\"ms\":100}}"
            ),
        )
    })?;
    let Value::Object(obj) = value else {
        return Err(err(
            "(body)",
            "expected a JSON object such as {\"op\":\"vent_all\"}",
        ));
    };
    let names = || OPS.iter().map(|(n, _)| *n).collect::<Vec<_>>().join(", ");
    let op = match obj.get("op") {
        Some(Value::String(s)) => s.as_str(),
        Some(other) => {
            return Err(err(
                "op",
                format!("expected a string, one of {}; got {other}", names()),
            ))
        }
        None => return Err(err("op", format!("missing; expected one of {}", names()))),
    };
    let Some((_, fields)) = OPS.iter().find(|(n, _)| *n == op) else {
        return Err(err(
            "op",
            format!("unknown op {op:?}; expected one of {}", names()),
        ));
    };
    if let Some(extra) = obj
        .keys()
        .find(|k| k.as_str() != "op" && !fields.contains(&k.as_str()))
    {
        let takes = if fields.is_empty() {
            "no other fields".to_string()
        } else {
            format!("only {}", fields.join(", "))
        };
        return Err(err(
            extra.as_str(),
            format!("unknown field for op {op:?}, which takes {takes}"),
        ));
    }
    Ok(match op {
        "inflate" => ValveCommand::Inflate {
            channel: channel(&obj)?,
            ms: number(&obj, "ms")?,
        },
        "exhaust" => ValveCommand::Exhaust {
            channel: channel(&obj)?,
            ms: number(&obj, "ms")?,
        },
        "set" => ValveCommand::Set {
            times_ms: times(&obj)?,
        },
        "vent_all" => ValveCommand::VentAll,
        "rearm" => ValveCommand::Rearm,
        "led" => ValveCommand::Led { rgb: rgb(&obj)? },
        _ => unreachable!("every op of OPS is handled"),
    })
}

fn get<'a>(obj: &'a Map<String, Value>, field: &str) -> Result<&'a Value, RequestError> {
    obj.get(field).ok_or_else(|| err(field, "missing"))
}

fn channel(obj: &Map<String, Value>) -> Result<usize, RequestError> {
    let v = get(obj, "channel")?;
    match v.as_u64() {
        Some(c) => Ok(usize::try_from(c).unwrap_or(usize::MAX)),
        None => Err(err(
            "channel",
            format!("expected a whole number from 0 (c = 3 * segment + bladder), got {v}"),
        )),
    }
}

fn number(obj: &Map<String, Value>, field: &str) -> Result<f64, RequestError> {
    let v = get(obj, field)?;
    v.as_f64()
        .ok_or_else(|| err(field, format!("expected a number of milliseconds, got {v}")))
}

fn times(obj: &Map<String, Value>) -> Result<Vec<f64>, RequestError> {
    let v = get(obj, "times_ms")?;
    let Value::Array(items) = v else {
        return Err(err(
            "times_ms",
            format!("expected an array of inflation times in ms, one per channel, got {v}"),
        ));
    };
    items
        .iter()
        .enumerate()
        .map(|(i, x)| {
            x.as_f64().ok_or_else(|| {
                err(
                    format!("times_ms[{i}]"),
                    format!("expected a number of milliseconds, got {x}"),
                )
            })
        })
        .collect()
}

fn rgb(obj: &Map<String, Value>) -> Result<[u8; 3], RequestError> {
    let v = get(obj, "rgb")?;
    let items = match v {
        Value::Array(a) if a.len() == 3 => a,
        _ => {
            return Err(err(
                "rgb",
                format!("expected three brightnesses [r, g, b], 0 to 255 each, got {v}"),
            ))
        }
    };
    let mut out = [0u8; 3];
    for (i, x) in items.iter().enumerate() {
        out[i] = x
            .as_u64()
            .and_then(|n| u8::try_from(n).ok())
            .ok_or_else(|| {
                err(
                    format!("rgb[{i}]"),
                    format!("expected a whole number from 0 to 255, got {x}"),
                )
            })?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(text: &str) -> String {
        parse(text.as_bytes()).unwrap_err().field
    }

    #[test]
    fn every_op_parses() {
        assert_eq!(
            parse(br#"{"op":"inflate","channel":4,"ms":250}"#).unwrap(),
            ValveCommand::Inflate {
                channel: 4,
                ms: 250.0
            }
        );
        assert_eq!(
            parse(br#"{"op":"exhaust","channel":0,"ms":10.5}"#).unwrap(),
            ValveCommand::Exhaust {
                channel: 0,
                ms: 10.5
            }
        );
        assert_eq!(
            parse(br#"{"op":"set","times_ms":[1,2,3]}"#).unwrap(),
            ValveCommand::Set {
                times_ms: vec![1.0, 2.0, 3.0]
            }
        );
        assert_eq!(
            parse(br#"{"op":"vent_all"}"#).unwrap(),
            ValveCommand::VentAll
        );
        assert_eq!(parse(br#"{"op":"rearm"}"#).unwrap(), ValveCommand::Rearm);
        assert_eq!(
            parse(br#"{"op":"led","rgb":[255,0,9]}"#).unwrap(),
            ValveCommand::Led { rgb: [255, 0, 9] }
        );
    }

    #[test]
    fn errors_name_the_field() {
        assert_eq!(field("{not json"), "(body)");
        assert_eq!(field("[1,2]"), "(body)");
        assert_eq!(field(r#"{"channel":1}"#), "op");
        assert_eq!(field(r#"{"op":"explode"}"#), "op");
        assert!(parse(br#"{"op":"explode"}"#)
            .unwrap_err()
            .detail
            .contains("inflate"));
        assert_eq!(field(r#"{"op":7}"#), "op");
        assert_eq!(field(r#"{"op":"inflate","ms":5}"#), "channel");
        assert_eq!(field(r#"{"op":"inflate","channel":-1,"ms":5}"#), "channel");
        assert_eq!(field(r#"{"op":"inflate","channel":1.5,"ms":5}"#), "channel");
        assert_eq!(field(r#"{"op":"inflate","channel":1,"ms":"NaN"}"#), "ms");
        assert_eq!(field(r#"{"op":"inflate","channel":1}"#), "ms");
        assert_eq!(
            field(r#"{"op":"inflate","channel":1,"ms":5,"colour":1}"#),
            "colour"
        );
        assert_eq!(field(r#"{"op":"vent_all","channel":1}"#), "channel");
        assert_eq!(field(r#"{"op":"set","times_ms":5}"#), "times_ms");
        assert_eq!(field(r#"{"op":"set","times_ms":[0,"x"]}"#), "times_ms[1]");
        assert_eq!(field(r#"{"op":"led","rgb":[1,2]}"#), "rgb");
        assert_eq!(field(r#"{"op":"led","rgb":[1,2,256]}"#), "rgb[2]");
    }
}
