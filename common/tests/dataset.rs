//! MCAP datasets as a user meets them: written, read back, read by an
//! independent reader (Python `mcap`), and recovered after a killed writer.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::num::NonZeroU32;
use std::path::Path;
use std::process::Command;

use paul_common::dataset::foxglove::{CompressedImage, PoseInFrame, RIG_FRAME};
use paul_common::dataset::{
    parse_dataset, read_dataset, read_datasets, DatasetError, DatasetInfo, DatasetWriter,
    RecordingWriter, WriterOptions,
};
use paul_common::msg::{
    BeaconPose, ChannelMode, ChannelState, DatasetSample, SampleMeta, SampleSource, Spheres,
    ValveState,
};
use serde_json::Value;

const TOPIC: &str = "paul/dataset/sample";
const T0: u64 = 1_700_000_000_000_000_000;

fn info() -> DatasetInfo {
    DatasetInfo::new("sim-paul", "sim-50", SampleSource::Generated, 1000.0)
}

/// Sample `i` of the `sim-50` dataset, with numbers that are not round.
fn sample(i: u64) -> DatasetSample {
    let f = i as f64;
    DatasetSample {
        rig: "sim-paul".into(),
        dataset: "sim-50".into(),
        index: i,
        stamp_ns: T0 + i * 1_250_000_000,
        t_max_ms: 1000.0,
        times_pct: (0..9)
            .map(|c| ((i * 7 + c * 13) % 100) as f64 / 3.0)
            .collect(),
        position_mm: [f * 0.1 + 1.0 / 3.0, -f / 7.0, -390.0 + f * 0.01],
        quaternion_wxyz: [0.9998, 0.01, -0.015, 0.002 * f],
        euler_zyx_deg: [f * 0.5, -1.25, 2.0 / 3.0],
        spheres_mm: Spheres {
            green: [f, 0.0, -390.0],
            red: [f + 10.0, 0.0, -390.0],
            blue: [f, 10.0, -390.1],
        },
        reprojection_px: 0.2 + f / 1000.0,
        settle_ms: 850.0,
        meta: SampleMeta {
            pressure_bar: 1.2,
            temperature_c: 21.5,
            payload_g: 0.0,
        },
        source: SampleSource::Generated,
    }
}

fn write_dataset(path: &Path, n: u64) -> DatasetWriter {
    let mut writer = DatasetWriter::create(path, TOPIC, info()).unwrap();
    for i in 0..n {
        writer.write(&sample(i)).unwrap();
    }
    writer
}

/// Runs `script` with `python3` and the given arguments; `None`, with a
/// notice, when python3 or its `mcap` package is not installed.
fn python(script: &str, args: &[&Path]) -> Option<Value> {
    let probe = Command::new("python3").args(["-c", "import mcap"]).output();
    if !probe.is_ok_and(|o| o.status.success()) {
        eprintln!("NOTICE: python3 with the `mcap` package is not available (pip install mcap); skipping the independent-reader check");
        return None;
    }
    let out = Command::new("python3")
        .arg("-c")
        .arg(script)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "python reader failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).expect("python prints JSON"))
}

/// Prints what the Python `mcap` reader finds: summary statistics, channels
/// with their schemas, metadata, and every message.
const PY_DUMP: &str = r#"
import json, sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    out = {
        "message_count": summary.statistics.message_count,
        "chunk_count": summary.statistics.chunk_count,
        "channels": {c.topic: {"message_encoding": c.message_encoding,
                               "schema": summary.schemas[c.schema_id].name,
                               "schema_encoding": summary.schemas[c.schema_id].encoding,
                               "schema_data": json.loads(summary.schemas[c.schema_id].data)}
                     for c in summary.channels.values()},
        "metadata": [{"name": m.name, "metadata": dict(m.metadata)} for m in reader.iter_metadata()],
        "messages": [{"topic": c.topic, "log_time": m.log_time, "publish_time": m.publish_time,
                      "sequence": m.sequence, "data": json.loads(m.data)}
                     for (s, c, m) in reader.iter_messages()],
    }
print(json.dumps(out))
"#;

#[test]
fn fifty_samples_read_back_equal() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim-50.mcap");
    let writer = write_dataset(&path, 50);
    let info = writer.info().clone();
    let summary = writer.finish().unwrap();
    assert_eq!(summary.messages, 50);
    assert_eq!(
        summary.chunks, 51,
        "one chunk for the channel, one per sample"
    );

    let dataset = read_dataset(&path).unwrap();
    assert_eq!(dataset.samples, (0..50).map(sample).collect::<Vec<_>>());
    assert_eq!(dataset.report.samples, 50);
    assert_eq!(dataset.report.info, Some(info));
    assert!(dataset.report.is_complete(), "{:?}", dataset.report);
    assert_eq!(dataset.report.other_messages, 0);
}

#[test]
fn python_mcap_reads_the_same_fifty_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sim-50.mcap");
    let writer = write_dataset(&path, 50);
    let info = writer.info().clone();
    writer.finish().unwrap();
    let Some(out) = python(PY_DUMP, &[&path]) else {
        return;
    };

    assert_eq!(out["message_count"], 50);
    let channel = &out["channels"][TOPIC];
    assert_eq!(channel["schema"], "paul.DatasetSample");
    assert_eq!(channel["schema_encoding"], "jsonschema");
    assert_eq!(channel["message_encoding"], "json");
    assert_eq!(channel["schema_data"]["title"], "paul.DatasetSample");
    assert_eq!(out["channels"].as_object().unwrap().len(), 1);

    let messages = out["messages"].as_array().unwrap();
    assert_eq!(messages.len(), 50);
    for (i, m) in messages.iter().enumerate() {
        let expected = sample(i as u64);
        assert_eq!(m["topic"], TOPIC);
        assert_eq!(
            m["data"],
            serde_json::to_value(&expected).unwrap(),
            "message {i}"
        );
        assert_eq!(m["publish_time"], expected.stamp_ns);
        assert_eq!(m["log_time"], expected.stamp_ns);
        assert_eq!(m["sequence"], i as u64);
    }

    let metadata = out["metadata"].as_array().unwrap();
    assert_eq!(metadata.len(), 1);
    assert_eq!(metadata[0]["name"], "paul.dataset");
    let meta = &metadata[0]["metadata"];
    assert_eq!(meta["rig"], "sim-paul");
    assert_eq!(meta["dataset"], "sim-50");
    assert_eq!(meta["source"], "generated");
    assert_eq!(meta["t_max_ms"], "1000");
    assert_eq!(meta["created"], info.created.as_str());
}

#[test]
fn a_killed_writer_loses_nothing_flushed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let writer = write_dataset(&path, 10);
    // A kill: no finish, no destructor, nothing more reaches the file.
    std::mem::forget(writer);

    let dataset = read_dataset(&path).unwrap();
    assert_eq!(dataset.samples, (0..10).map(sample).collect::<Vec<_>>());
    assert_eq!(dataset.report.info.as_ref().unwrap().dataset, "sim-50");
    let why = dataset.report.truncated.expect("reported as truncated");
    assert!(why.contains("after 10 samples"), "{why}");
}

#[test]
fn a_file_cut_at_any_byte_yields_exactly_its_complete_samples() {
    const N: u64 = 12;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.mcap");
    let mut writer = DatasetWriter::create(&path, TOPIC, info()).unwrap();
    // File length once sample i is flushed: its chunk and index end there.
    let mut flushed_at = Vec::new();
    for i in 0..N {
        writer.write(&sample(i)).unwrap();
        flushed_at.push(std::fs::metadata(&path).unwrap().len() as usize);
    }
    writer.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();

    for cut in 0..bytes.len() {
        let dataset = parse_dataset(&bytes[..cut], format!("cut at {cut}"))
            .unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
        // Samples whose flush had completed by this byte; the next one may
        // also be whole (its chunk written, its message index not yet).
        let flushed = flushed_at.iter().filter(|&&end| end <= cut).count() as u64;
        let got = dataset.samples.len() as u64;
        assert!(
            got == flushed || got == flushed + 1,
            "cut at {cut} of {}: {got} samples recovered, {flushed} were flushed",
            bytes.len()
        );
        // No garbage: what is recovered is exactly what was written.
        assert_eq!(dataset.samples, (0..got).map(sample).collect::<Vec<_>>());
        assert!(!dataset.report.is_complete(), "cut at {cut}");
    }
    assert!(parse_dataset(&bytes, "whole").unwrap().report.is_complete());
}

#[test]
fn flush_every_n_loses_at_most_the_unflushed_samples() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("batched.mcap");
    let options = WriterOptions {
        flush_every: NonZeroU32::new(5).unwrap(),
        ..WriterOptions::default()
    };
    let mut writer = DatasetWriter::create_with(&path, TOPIC, info(), options).unwrap();
    for i in 0..12 {
        writer.write(&sample(i)).unwrap();
    }
    std::mem::forget(writer);
    assert_eq!(read_dataset(&path).unwrap().samples.len(), 10);
}

#[test]
fn a_sample_of_another_dataset_or_source_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("d.mcap");
    let mut writer = write_dataset(&path, 1);
    let mut measured = sample(1);
    measured.source = SampleSource::Camera;
    let err = writer.write(&measured).unwrap_err();
    assert!(matches!(
        err,
        DatasetError::Mismatch {
            field: "source",
            ..
        }
    ));
    assert!(
        err.to_string().contains("sample 1 has source camera"),
        "{err}"
    );

    let mut other = sample(1);
    other.dataset = "sim-1200".into();
    let err = writer.write(&other).unwrap_err().to_string();
    assert!(
        err.contains("dataset sim-1200") && err.contains("sim-50"),
        "{err}"
    );
    writer.finish().unwrap();
    assert_eq!(read_dataset(&path).unwrap().samples, vec![sample(0)]);
}

#[test]
fn a_nan_is_refused_and_the_file_stays_readable() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nan.mcap");
    let mut writer = write_dataset(&path, 2);
    let mut bad = sample(2);
    bad.reprojection_px = f64::NAN;
    let err = writer.write(&bad).unwrap_err().to_string();
    assert!(
        err.contains("$.reprojection_px is not a finite number"),
        "{err}"
    );
    writer.write(&sample(3)).unwrap();
    writer.finish().unwrap();
    let indices: Vec<u64> = read_dataset(&path)
        .unwrap()
        .samples
        .iter()
        .map(|s| s.index)
        .collect();
    assert_eq!(indices, [0, 1, 3]);
}

#[test]
fn a_file_that_is_not_mcap_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("samples.csv");
    std::fs::write(&path, "index,t0,t1\n0,10,20\n").unwrap();
    let err = read_dataset(&path).unwrap_err();
    assert!(matches!(err, DatasetError::NotMcap { .. }));
    let text = err.to_string();
    assert!(
        text.contains("samples.csv") && text.contains("not an MCAP file"),
        "{text}"
    );

    let missing = dir.path().join("missing.mcap");
    let text = read_dataset(&missing).unwrap_err().to_string();
    assert!(
        text.contains("missing.mcap: cannot read the file"),
        "{text}"
    );
}

#[test]
fn an_invalid_message_on_the_dataset_channel_is_named_with_its_position() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.mcap");
    let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    let mut w = mcap::Writer::new(file).unwrap();
    let schema = w
        .add_schema("paul.DatasetSample", "jsonschema", b"{}")
        .unwrap();
    let ch = w
        .add_channel(schema, TOPIC, "json", &Default::default())
        .unwrap();
    let bodies = [
        serde_json::to_vec(&sample(0)).unwrap(),
        serde_json::to_vec(&sample(1)).unwrap(),
        br#"{"rig":"sim-paul","index":"two"}"#.to_vec(),
    ];
    for (i, body) in bodies.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: i as u32 + 100,
            log_time: i as u64,
            publish_time: i as u64,
        };
        w.write_to_known_channel(&header, body).unwrap();
    }
    w.finish().unwrap();
    drop(w);

    let err = read_dataset(&path).unwrap_err();
    match &err {
        DatasetError::BadSample {
            position, sequence, ..
        } => assert_eq!((*position, *sequence), (2, 102)),
        other => panic!("expected BadSample, got {other}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("bad.mcap: message 2 (sequence 102) on dataset channel `paul/dataset/sample` is not a valid DatasetSample"),
        "{text}"
    );
}

#[test]
fn sessions_are_joined_without_repeats() {
    let dir = tempfile::tempdir().unwrap();
    let a = dir.path().join("a.mcap");
    let b = dir.path().join("b.mcap");
    write_dataset(&a, 5).finish().unwrap();
    let mut writer = DatasetWriter::create(
        &b,
        TOPIC,
        DatasetInfo::new("sim-paul", "sim-b", SampleSource::Generated, 1000.0),
    )
    .unwrap();
    let in_b = |i| DatasetSample {
        dataset: "sim-b".into(),
        ..sample(i)
    };
    for i in 0..3 {
        writer.write(&in_b(i)).unwrap();
    }
    std::mem::forget(writer); // b was killed

    let union = read_datasets([&a, &b, &a]).unwrap();
    let mut expected: Vec<_> = (0..5).map(sample).collect();
    expected.extend((0..3).map(in_b));
    assert_eq!(union.samples, expected);
    assert_eq!(union.duplicates, 5);
    assert_eq!(union.sessions.len(), 3);
    assert!(union.sessions[0].is_complete());
    assert!(!union.sessions[1].is_complete());
    assert_eq!(union.sessions[1].samples, 3);
}

fn beacon(i: u64) -> BeaconPose {
    BeaconPose {
        stamp_ns: T0 + i * 33_000_000,
        seq: i,
        valid: true,
        reason: None,
        position_mm: [1.0, 2.0, -390.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        euler_zyx_deg: [0.0, 0.0, 0.0],
        spheres_mm: Spheres::default(),
        reprojection_px: 0.3,
    }
}

#[test]
fn a_recording_of_poses_images_and_valves_opens_in_other_readers() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.mcap");
    let mut rec = RecordingWriter::create(&path, WriterOptions::default()).unwrap();
    let poses = rec.add_channel::<PoseInFrame>("paul/beacon/pose").unwrap();
    let images = rec
        .add_channel::<CompressedImage>("paul/camera/cam0/image")
        .unwrap();
    let valves = rec.add_channel::<ValveState>("paul/valves/state").unwrap();
    let samples = rec.add_channel::<DatasetSample>(TOPIC).unwrap();
    let jpeg = vec![0xff, 0xd8, 0xff, 0xe0, 0x00, 0x10, 0xff, 0xd9];
    for i in 0..3 {
        let pose = PoseInFrame::from_beacon(&beacon(i), RIG_FRAME).unwrap();
        rec.write_at(poses, T0 + i * 40_000_000, &pose).unwrap();
        let image = CompressedImage::jpeg(beacon(i).stamp_ns, "cam0", jpeg.clone());
        rec.write_at(images, T0 + i * 40_000_000 + 1, &image)
            .unwrap();
    }
    let state = ValveState {
        stamp_ns: T0,
        connected: true,
        latched_fault: None,
        channels: vec![ChannelState {
            mode: ChannelMode::Hold,
            fill_ms: 0.0,
            budget_left_ms: 1000.0,
        }],
        ..Default::default()
    };
    rec.write_at(valves, T0 + 5, &state).unwrap();
    rec.write(samples, &sample(0)).unwrap();
    let summary = rec.finish().unwrap();
    assert_eq!(summary.messages, 8);

    let dataset = read_dataset(&path).unwrap();
    assert_eq!(dataset.samples, vec![sample(0)]);
    assert_eq!(dataset.report.other_messages, 7);
    assert_eq!(dataset.report.info, None);

    let Some(out) = python(PY_DUMP, &[&path]) else {
        return;
    };
    let channels = &out["channels"];
    for (topic, schema) in [
        ("paul/beacon/pose", "foxglove.PoseInFrame"),
        ("paul/camera/cam0/image", "foxglove.CompressedImage"),
        ("paul/valves/state", "paul.ValveState"),
        (TOPIC, "paul.DatasetSample"),
    ] {
        assert_eq!(channels[topic]["schema"], schema, "{topic}");
        assert_eq!(channels[topic]["schema_encoding"], "jsonschema", "{topic}");
        assert_eq!(channels[topic]["message_encoding"], "json", "{topic}");
    }
    let messages = out["messages"].as_array().unwrap();
    assert_eq!(messages.len(), 8);
    let first_pose = messages
        .iter()
        .find(|m| m["topic"] == "paul/beacon/pose")
        .unwrap();
    assert_eq!(
        first_pose["data"],
        serde_json::json!({"timestamp":{"sec":1_700_000_000u64,"nsec":0},"frame_id":"rig",
            "pose":{"position":{"x":0.001,"y":0.002,"z":-0.39},"orientation":{"x":0.0,"y":0.0,"z":0.0,"w":1.0}}})
    );
    assert_eq!(first_pose["log_time"], T0);
    let image = messages
        .iter()
        .find(|m| m["topic"] == "paul/camera/cam0/image")
        .unwrap();
    assert_eq!(image["data"]["format"], "jpeg");
    assert_eq!(image["data"]["data"], "/9j/4AAQ/9k=");
}

#[test]
fn damage_inside_a_finished_file_is_an_error_not_a_truncation() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.mcap");
    write_dataset(&path, 5).finish().unwrap();
    let mut bytes = std::fs::read(&path).unwrap();
    // A byte in the middle of the data section: inside some sample's chunk.
    let at = bytes.len() / 3;
    bytes[at] ^= 0x40;
    let err = parse_dataset(&bytes, "flipped.mcap").unwrap_err();
    assert!(matches!(err, DatasetError::Corrupt { .. }), "{err}");
    assert!(
        err.to_string()
            .starts_with("flipped.mcap: damaged MCAP file after"),
        "{err}"
    );
}
