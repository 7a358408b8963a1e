//! The JSON Schemas the recordings carry (derived from the message types by
//! `schemars`) against a validator that is not ours: Python's `jsonschema`
//! (draft 2020-12) checks each schema itself, accepts what the types write
//! (real samples of the shipped dataset, a valve state with a hold, a
//! Foxglove pose and image) and refuses an instance with a field of the
//! wrong type or a missing required one.

use std::process::Command;

use paul_common::dataset::foxglove::{CompressedImage, PoseInFrame, RIG_FRAME};
use paul_common::dataset::{read_dataset, JsonMessage};
use paul_common::msg::{BeaconPose, ChannelMode, ChannelState, ValveHold, ValveState};
use paul_integration::{output_text, root};
use serde_json::{json, Value};

/// What Python's validator says of each `(schema, instance)`: `None` when
/// valid, else its message.
fn python_verdicts(cases: &[(Value, Value)]) -> Vec<Option<String>> {
    const SCRIPT: &str = r#"
import json, sys
import jsonschema
out = []
for schema, instance in json.load(sys.stdin):
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    errors = sorted(cls(schema).iter_errors(instance), key=lambda e: list(e.path))
    out.append(None if not errors else errors[0].message + " at " + "/".join(map(str, errors[0].path)))
print(json.dumps(out))
"#;
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("cases.json");
    std::fs::write(&input, serde_json::to_vec(cases).unwrap()).unwrap();
    let out = Command::new("python3")
        .args(["-c", SCRIPT])
        .stdin(std::fs::File::open(&input).unwrap())
        .output()
        .expect("python3 (scripts/setup.sh installs jsonschema)");
    assert!(out.status.success(), "{}", output_text(&out));
    serde_json::from_slice(&out.stdout).unwrap()
}

fn case<T: JsonMessage>(value: &T) -> (Value, Value) {
    (T::json_schema(), serde_json::to_value(value).unwrap())
}

#[test]
fn recorded_messages_conform_to_their_derived_schemas_by_pythons_jsonschema() {
    let data = read_dataset(root().join("recordings/sim-paul-1200.mcap")).unwrap();
    let mut cases: Vec<(Value, Value)> = data.samples.iter().take(20).map(case).collect();
    let state = ValveState {
        stamp_ns: 12,
        connected: true,
        latched_fault: Some("heartbeat lost".into()),
        channels: vec![
            ChannelState {
                mode: ChannelMode::Exhaust,
                fill_ms: 50.0,
                budget_left_ms: 950.0,
            };
            9
        ],
        times_ms: vec![0.0; 9],
        hold: Some(ValveHold {
            holder: "campaign c-1".into(),
            what: "uniform campaign".into(),
            since_ns: 5,
            expires_in_ms: 2500.0,
        }),
        ..ValveState::default()
    };
    cases.push(case(&state));
    let beacon = BeaconPose {
        stamp_ns: 1_700_000_000_250_000_000,
        seq: 7,
        valid: true,
        reason: None,
        position_mm: [12.5, -40.0, -390.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        euler_zyx_deg: [0.0, 0.0, 0.0],
        spheres_mm: Default::default(),
        reprojection_px: 0.4,
    };
    cases.push(case(&PoseInFrame::from_beacon(&beacon, RIG_FRAME).unwrap()));
    cases.push(case(&CompressedImage::jpeg(
        5,
        "cam0",
        vec![0xff, 0xd8, 0xff, 0xd9],
    )));
    let good = cases.len();

    // What the validator must refuse: a wrong type, a missing field, a
    // valve mode that is not one.
    let mut wrong_type = cases[0].clone();
    wrong_type.1["meta"]["payload_g"] = json!("heavy");
    let mut missing = cases[0].clone();
    missing.1.as_object_mut().unwrap().remove("position_mm");
    let mut bad_mode = case(&state);
    bad_mode.1["channels"][0]["mode"] = json!("pump");
    cases.extend([wrong_type, missing, bad_mode]);

    let verdicts = python_verdicts(&cases);
    assert_eq!(verdicts.len(), cases.len());
    for (i, v) in verdicts[..good].iter().enumerate() {
        assert!(v.is_none(), "case {i} refused: {v:?}\n{}", cases[i].1);
    }
    let refused: Vec<&String> = verdicts[good..].iter().flatten().collect();
    assert_eq!(refused.len(), 3, "{:?}", &verdicts[good..]);
    assert!(refused[0].contains("payload_g"), "{}", refused[0]);
    assert!(refused[1].contains("position_mm"), "{}", refused[1]);
    assert!(refused[2].contains("pump"), "{}", refused[2]);
    println!("FIGURES jsonschema: {good} instances of 4 derived schemas valid, 3 bad ones refused");
}
