//! Parsing of `<ns>/valves/command` payloads into a [`ValveRequest`] (a
//! [`ValveCommand`] and the optional `holder` every op takes), with errors
//! that name the field and say what was expected.
//!
//! serde's own messages for the tagged enum do not always name the field (a
//! negative channel reads "invalid value: integer `-1`, expected usize"), so
//! the JSON is walked by hand. Ranges that depend on the rig (channel count,
//! budget) are checked by [`crate::policy`].

use paul_common::msg::{ValveCommand, ValveRequest, HOLD_LEASE_RANGE_MS};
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
    ("hold", &["what", "lease_ms"]),
    ("release", &[]),
];

/// The field every op takes besides its own: who sends it.
const HOLDER: &str = "holder";

/// Parses one request payload.
pub fn parse(payload: &[u8]) -> Result<ValveRequest, RequestError> {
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
        .find(|k| k.as_str() != "op" && k.as_str() != HOLDER && !fields.contains(&k.as_str()))
    {
        let takes = if fields.is_empty() {
            format!("no other field than {HOLDER}")
        } else {
            format!("only {} (and {HOLDER})", fields.join(", "))
        };
        return Err(err(
            extra.as_str(),
            format!("unknown field for op {op:?}, which takes {takes}"),
        ));
    }
    let holder = holder(&obj)?;
    let command = match op {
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
        "hold" | "release" if holder.is_none() => {
            return Err(err(
                HOLDER,
                format!("missing; op {op:?} needs the holder's name, e.g. \"campaign c-3\""),
            ))
        }
        "hold" => ValveCommand::Hold {
            what: what(&obj)?,
            lease_ms: lease(&obj)?,
        },
        "release" => ValveCommand::Release,
        _ => unreachable!("every op of OPS is handled"),
    };
    Ok(ValveRequest { command, holder })
}

fn holder(obj: &Map<String, Value>) -> Result<Option<String>, RequestError> {
    match obj.get(HOLDER) {
        None => Ok(None),
        Some(Value::String(s)) if !s.trim().is_empty() => Ok(Some(s.clone())),
        Some(v) => Err(err(
            HOLDER,
            format!(
                "expected the holder's name, a non-empty string such as \"campaign c-3\", got {v}"
            ),
        )),
    }
}

fn what(obj: &Map<String, Value>) -> Result<String, RequestError> {
    match obj.get("what") {
        None => Ok(String::new()),
        Some(Value::String(s)) => Ok(s.clone()),
        Some(v) => Err(err(
            "what",
            format!("expected a string saying what the holder does, got {v}"),
        )),
    }
}

fn lease(obj: &Map<String, Value>) -> Result<Option<f64>, RequestError> {
    let Some(v) = obj.get("lease_ms") else {
        return Ok(None);
    };
    match v.as_f64() {
        Some(ms) if HOLD_LEASE_RANGE_MS.contains(&ms) => Ok(Some(ms)),
        _ => Err(err(
            "lease_ms",
            format!(
                "expected a number of milliseconds from {} to {}, got {v}",
                HOLD_LEASE_RANGE_MS.start(),
                HOLD_LEASE_RANGE_MS.end()
            ),
        )),
    }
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

    /// The command of a request without a holder.
    fn cmd(text: &[u8]) -> ValveCommand {
        let r = parse(text).unwrap();
        assert_eq!(r.holder, None);
        r.command
    }

    #[test]
    fn hold_release_and_the_holder_of_every_op() {
        assert_eq!(
            parse(br#"{"op":"hold","holder":"campaign c-3","what":"uniform campaign, 12 samples","lease_ms":2000}"#)
                .unwrap(),
            ValveRequest::new(
                ValveCommand::Hold {
                    what: "uniform campaign, 12 samples".into(),
                    lease_ms: Some(2000.0)
                },
                Some("campaign c-3")
            )
        );
        assert_eq!(
            parse(br#"{"op":"hold","holder":"motion"}"#).unwrap(),
            ValveRequest::new(
                ValveCommand::Hold {
                    what: String::new(),
                    lease_ms: None
                },
                Some("motion")
            )
        );
        assert_eq!(
            parse(br#"{"op":"release","holder":"motion"}"#).unwrap(),
            ValveRequest::new(ValveCommand::Release, Some("motion"))
        );
        assert_eq!(
            parse(br#"{"op":"set","times_ms":[1,2],"holder":"motion"}"#).unwrap(),
            ValveRequest::new(
                ValveCommand::Set {
                    times_ms: vec![1.0, 2.0]
                },
                Some("motion")
            )
        );
        assert_eq!(
            parse(br#"{"op":"vent_all","holder":"x"}"#).unwrap(),
            ValveRequest::new(ValveCommand::VentAll, Some("x"))
        );
        // What a client's serialised request looks like parses back the same.
        let sent = ValveRequest::new(ValveCommand::Led { rgb: [1, 2, 3] }, Some("campaign c-1"));
        assert_eq!(parse(&serde_json::to_vec(&sent).unwrap()).unwrap(), sent);
        // Errors name the field.
        assert_eq!(field(r#"{"op":"hold"}"#), "holder");
        assert_eq!(field(r#"{"op":"release"}"#), "holder");
        assert_eq!(field(r#"{"op":"hold","holder":""}"#), "holder");
        assert_eq!(field(r#"{"op":"set","times_ms":[],"holder":7}"#), "holder");
        assert_eq!(field(r#"{"op":"hold","holder":"x","what":1}"#), "what");
        assert_eq!(
            field(r#"{"op":"hold","holder":"x","lease_ms":499}"#),
            "lease_ms"
        );
        assert_eq!(
            field(r#"{"op":"hold","holder":"x","lease_ms":30001}"#),
            "lease_ms"
        );
        assert_eq!(
            field(r#"{"op":"hold","holder":"x","lease_ms":"3s"}"#),
            "lease_ms"
        );
        assert_eq!(field(r#"{"op":"release","holder":"x","what":"y"}"#), "what");
        assert!(parse(br#"{"op":"hold","holder":"x","lease_ms":500}"#).is_ok());
        assert!(parse(br#"{"op":"hold","holder":"x","lease_ms":30000}"#).is_ok());
    }

    #[test]
    fn every_op_parses() {
        assert_eq!(
            cmd(br#"{"op":"inflate","channel":4,"ms":250}"#),
            ValveCommand::Inflate {
                channel: 4,
                ms: 250.0
            }
        );
        assert_eq!(
            cmd(br#"{"op":"exhaust","channel":0,"ms":10.5}"#),
            ValveCommand::Exhaust {
                channel: 0,
                ms: 10.5
            }
        );
        assert_eq!(
            cmd(br#"{"op":"set","times_ms":[1,2,3]}"#),
            ValveCommand::Set {
                times_ms: vec![1.0, 2.0, 3.0]
            }
        );
        assert_eq!(cmd(br#"{"op":"vent_all"}"#), ValveCommand::VentAll);
        assert_eq!(cmd(br#"{"op":"rearm"}"#), ValveCommand::Rearm);
        assert_eq!(
            cmd(br#"{"op":"led","rgb":[255,0,9]}"#),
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
