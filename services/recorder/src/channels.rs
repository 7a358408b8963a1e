//! How a message received on a zenoh key is stored: which MCAP channels
//! (schema, encoding) it goes on and with which bytes. Plain and synchronous.
//!
//! - `<ns>/beacon/pose`: as published (`paul.BeaconPose`, replayable) and, when
//!   valid, as `foxglove.PoseInFrame` on the same topic, for Foxglove;
//! - `<ns>/camera/<cam>/image`: `foxglove.CompressedImage` (JPEG in base64);
//! - `<ns>/valves/state`, `<ns>/dataset/sample`: our JSON schemas;
//! - anything else: as published, JSON with a permissive schema, other bytes
//!   schemaless with the zenoh encoding as message encoding;
//! - and, from the simulated truth, beacon poses and blobs, the live view's
//!   scene topics ([`scene_records`], `paul_common::scene`, the code
//!   `paul-viz` streams with) in Foxglove's protobuf schemas.

use paul_common::dataset::foxglove::{CompressedImage, PoseInFrame, RIG_FRAME};
use paul_common::dataset::{JsonMessage, DATASET_SAMPLE_SCHEMA, VALVE_STATE_SCHEMA};
use paul_common::msg::{BeaconPose, CameraBlobs, DatasetSample, SimTruth, ValveState};
use paul_common::scene::{self, SceneBuilder};

/// Schema name of raw beacon poses.
pub const BEACON_POSE_SCHEMA: &str = "paul.BeaconPose";
/// Schema name of any other JSON message.
pub const JSON_SCHEMA: &str = "paul.Json";

/// One message received from zenoh.
#[derive(Debug, Clone, PartialEq)]
pub struct Incoming {
    pub key: String,
    /// The zenoh encoding, e.g. `application/json`.
    pub encoding: String,
    pub payload: Vec<u8>,
    /// When the recorder received it, ns since the Unix epoch.
    pub received_ns: u64,
}

/// One MCAP message to write: its channel (topic + schema) and bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    pub topic: String,
    pub schema: Schema,
    pub publish_ns: u64,
    pub data: Vec<u8>,
}

/// A channel's schema and message encoding; channels are keyed by
/// `(topic, schema name)`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Schema {
    /// Empty for a schemaless channel.
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
    pub message_encoding: String,
}

impl Schema {
    fn json<T: JsonMessage>() -> Self {
        Self::named_json(T::SCHEMA_NAME, &T::json_schema().to_string())
    }

    fn named_json(name: &str, schema: &str) -> Self {
        Self {
            name: name.to_owned(),
            encoding: "jsonschema".into(),
            data: schema.as_bytes().to_vec(),
            message_encoding: "json".into(),
        }
    }

    fn any_json(key: &str) -> Self {
        let text = format!(
            r#"{{"title":"{JSON_SCHEMA}","description":"JSON as published on {}"}}"#,
            key.replace(['"', '\\'], "")
        );
        Self::named_json(JSON_SCHEMA, &text)
    }

    fn bytes(encoding: &str) -> Self {
        Self {
            name: String::new(),
            encoding: String::new(),
            data: Vec::new(),
            message_encoding: encoding.to_owned(),
        }
    }
}

/// The stamp a JSON message carries (`stamp_ns`), if any.
fn json_stamp(payload: &[u8]) -> Option<u64> {
    #[derive(serde::Deserialize)]
    struct Stamp {
        stamp_ns: u64,
    }
    serde_json::from_slice::<Stamp>(payload)
        .ok()
        .map(|s| s.stamp_ns)
}

/// What to write for `msg`, received under namespace `ns`.
pub fn records(ns: &str, msg: &Incoming) -> Vec<Record> {
    let rest = msg.key.strip_prefix(ns).and_then(|r| r.strip_prefix('/'));
    let stamp = || json_stamp(&msg.payload).unwrap_or(msg.received_ns);
    let plain = |schema: Schema, publish_ns: u64| Record {
        topic: msg.key.clone(),
        schema,
        publish_ns,
        data: msg.payload.clone(),
    };
    match rest {
        Some("beacon/pose") => {
            if let Ok(pose) = serde_json::from_slice::<BeaconPose>(&msg.payload) {
                let raw = Schema::named_json(BEACON_POSE_SCHEMA, BEACON_POSE_JSON_SCHEMA);
                let mut out = vec![plain(raw, pose.stamp_ns)];
                if let Some(view) = PoseInFrame::from_beacon(&pose, RIG_FRAME) {
                    if let Ok(data) = serde_json::to_vec(&view) {
                        out.push(Record {
                            topic: msg.key.clone(),
                            schema: Schema::json::<PoseInFrame>(),
                            publish_ns: pose.stamp_ns,
                            data,
                        });
                    }
                }
                return out;
            }
        }
        Some("valves/state") if serde_json::from_slice::<ValveState>(&msg.payload).is_ok() => {
            return vec![plain(Schema::json::<ValveState>(), stamp())];
        }
        Some("dataset/sample") if serde_json::from_slice::<DatasetSample>(&msg.payload).is_ok() => {
            return vec![plain(Schema::json::<DatasetSample>(), stamp())];
        }
        Some(r) if r.starts_with("camera/") && r.ends_with("/image") => {
            let cam = r
                .strip_prefix("camera/")
                .and_then(|c| c.strip_suffix("/image"))
                .unwrap_or("camera");
            let image = CompressedImage::jpeg(msg.received_ns, cam, msg.payload.clone());
            if let Ok(data) = serde_json::to_vec(&image) {
                return vec![Record {
                    topic: msg.key.clone(),
                    schema: Schema::json::<CompressedImage>(),
                    publish_ns: msg.received_ns,
                    data,
                }];
            }
        }
        _ => {}
    }
    if serde_json::from_slice::<serde::de::IgnoredAny>(&msg.payload).is_ok() {
        vec![plain(Schema::any_json(&msg.key), stamp())]
    } else {
        vec![plain(Schema::bytes(&msg.encoding), msg.received_ns)]
    }
}

/// The scene messages `msg` gives (see `paul_common::scene`), encoded as
/// Foxglove's SDK logs them; `builder` keeps what the scene needs between
/// messages (whether a simulated truth is coming, when the camera transforms
/// were last written).
pub fn scene_records(builder: &mut SceneBuilder, ns: &str, msg: &Incoming) -> Vec<Record> {
    let rest = msg.key.strip_prefix(ns).and_then(|r| r.strip_prefix('/'));
    let outputs = match rest {
        Some("sim/truth") => match serde_json::from_slice::<SimTruth>(&msg.payload) {
            Ok(t) => builder.on_truth(&t),
            Err(_) => Vec::new(),
        },
        Some("beacon/pose") => match serde_json::from_slice::<BeaconPose>(&msg.payload) {
            Ok(p) => builder.on_pose(&p),
            Err(_) => Vec::new(),
        },
        Some(r) if r.starts_with("camera/") && r.ends_with("/blobs") => {
            match serde_json::from_slice::<CameraBlobs>(&msg.payload) {
                Ok(mut b) => {
                    if let Some(cam) = r
                        .strip_prefix("camera/")
                        .and_then(|c| c.strip_suffix("/blobs"))
                    {
                        b.cam = cam.to_owned();
                    }
                    vec![builder.on_blobs(&b)]
                }
                Err(_) => Vec::new(),
            }
        }
        _ => Vec::new(),
    };
    outputs
        .into_iter()
        .filter_map(|out| {
            let e = scene::encode(&out.message)?;
            Some(Record {
                topic: out.topic,
                schema: Schema {
                    name: e.schema_name,
                    encoding: e.schema_encoding,
                    data: e.schema_data,
                    message_encoding: e.message_encoding,
                },
                publish_ns: out.stamp_ns,
                data: e.data,
            })
        })
        .collect()
}

/// The schemas of the live view's scene topics, which the recorder derives.
pub const SCENE_SCHEMAS: &[&str] = &[
    "foxglove.SceneUpdate",
    "foxglove.FrameTransforms",
    "foxglove.ImageAnnotations",
    "foxglove.CameraCalibration",
];

/// Whether a schema is one of ours that the recorder derives (a view for
/// Foxglove that replay does not republish).
pub fn is_view(schema: &str) -> bool {
    schema == paul_common::dataset::foxglove::POSE_IN_FRAME_SCHEMA
        || SCENE_SCHEMAS.contains(&schema)
}

/// The schemas the recorder writes, by name, so readers can check them.
pub const KNOWN_SCHEMAS: &[&str] = &[
    BEACON_POSE_SCHEMA,
    JSON_SCHEMA,
    DATASET_SAMPLE_SCHEMA,
    VALVE_STATE_SCHEMA,
];

const BEACON_POSE_JSON_SCHEMA: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"paul.BeaconPose","description":"The triangulated beacon (DESIGN §11): lengths mm, angles deg","type":"object","properties":{"stamp_ns":{"type":"integer","minimum":0},"seq":{"type":"integer","minimum":0},"valid":{"type":"boolean"},"reason":{"type":"string"},"position_mm":{"type":"array","items":{"type":"number"}},"quaternion_wxyz":{"type":"array","items":{"type":"number"}},"euler_zyx_deg":{"type":"array","items":{"type":"number"}},"spheres_mm":{"type":"object"},"reprojection_px":{"type":"number"}},"required":["stamp_ns","seq","valid","position_mm","quaternion_wxyz","euler_zyx_deg","spheres_mm","reprojection_px"]}"#;

#[cfg(test)]
mod tests {
    use super::*;

    fn incoming(key: &str, payload: &str) -> Incoming {
        Incoming {
            key: key.into(),
            encoding: "application/json".into(),
            payload: payload.as_bytes().to_vec(),
            received_ns: 77,
        }
    }

    #[test]
    fn a_valid_beacon_pose_is_kept_and_drawn() {
        let text = r#"{"stamp_ns":5,"seq":1,"valid":true,"position_mm":[1,2,-390],"quaternion_wxyz":[1,0,0,0],"euler_zyx_deg":[0,0,0],"spheres_mm":{"green":[1,2,-390],"red":[11,2,-390],"blue":[1,12,-390]},"reprojection_px":0.3}"#;
        let r = records("paul", &incoming("paul/beacon/pose", text));
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].schema.name, BEACON_POSE_SCHEMA);
        assert_eq!(r[0].data, text.as_bytes());
        assert_eq!(r[1].schema.name, "foxglove.PoseInFrame");
        assert!(is_view(&r[1].schema.name));
        assert_eq!(r[1].publish_ns, 5);
        serde_json::from_str::<serde::de::IgnoredAny>(BEACON_POSE_JSON_SCHEMA).unwrap();
    }

    #[test]
    fn images_become_compressed_images() {
        let mut msg = incoming("paul/camera/cam1/image", "");
        msg.payload = vec![0xff, 0xd8, 0xff, 0xd9];
        msg.encoding = "image/jpeg".into();
        let r = records("paul", &msg);
        assert_eq!(r[0].schema.name, "foxglove.CompressedImage");
        let img: CompressedImage = serde_json::from_slice(&r[0].data).unwrap();
        assert_eq!(img.frame_id, "cam1");
        assert_eq!(img.data, msg.payload);
    }

    fn scene_builder() -> SceneBuilder {
        SceneBuilder::new(
            &paul_common::Keys::new("paul"),
            scene::RigGeometry::default(),
            Vec::new(),
        )
    }

    #[test]
    fn truth_poses_and_blobs_give_the_scene_topics() {
        let mut b = scene_builder();
        let truth = r#"{"stamp_ns":9,"sim_time_s":0.1,"fills_ms":[0,0,0,0,0,0,0,0,0],"position_mm":[0,0,-390],"quaternion_wxyz":[1,0,0,0],"spheres_mm":{"green":[0,0,-390],"red":[25,0,-390],"blue":[0,25,-390]},"payload_g":0,"punctured":[]}"#;
        let r = scene_records(&mut b, "paul", &incoming("paul/sim/truth", truth));
        assert_eq!(r[0].topic, "paul/viz/scene");
        assert_eq!(r[0].schema.name, "foxglove.SceneUpdate");
        assert_eq!(r[0].schema.message_encoding, "protobuf");
        assert_eq!(r[0].publish_ns, 9);
        assert!(is_view(&r[0].schema.name));
        let blobs = r#"{"cam":"x","seq":1,"stamp_ns":4,"blobs":[{"color":"red","u":1,"v":2,"radius_px":3,"score":1}]}"#;
        let r = scene_records(&mut b, "paul", &incoming("paul/camera/cam0/blobs", blobs));
        assert_eq!(r[0].topic, "paul/camera/cam0/annotations");
        assert_eq!(r[0].schema.name, "foxglove.ImageAnnotations");
        assert!(scene_records(&mut b, "paul", &incoming("paul/valves/state", "{}")).is_empty());
    }

    #[test]
    fn other_json_and_bytes_are_kept_as_they_are() {
        let r = records(
            "paul",
            &incoming("paul/sim/truth", r#"{"stamp_ns":9,"x":1}"#),
        );
        assert_eq!(r[0].schema.name, JSON_SCHEMA);
        assert_eq!(r[0].publish_ns, 9);
        let mut msg = incoming("paul/x/raw", "");
        msg.payload = vec![0, 159, 146, 150];
        msg.encoding = "application/octet-stream".into();
        let r = records("paul", &msg);
        assert_eq!(r[0].schema.name, "");
        assert_eq!(r[0].schema.message_encoding, "application/octet-stream");
        assert_eq!(r[0].publish_ns, 77);
        // A bad valve state is still recorded, just not under its schema.
        let r = records("paul", &incoming("paul/valves/state", r#"{"nope":1}"#));
        assert_eq!(r[0].schema.name, JSON_SCHEMA);
    }
}
