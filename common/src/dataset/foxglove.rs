//! Foxglove's well-known schemas in their JSON form, so Foxglove opens our
//! recordings: `foxglove.PoseInFrame` for beacon poses and
//! `foxglove.CompressedImage` for camera frames.
//!
//! Foxglove matches these by exact schema name and expects SI units: a pose
//! position is in metres (the rig's mm are divided by 1000), times are
//! `{"sec", "nsec"}` and image bytes are a base64 string.

use base64::Engine as _;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use serde_json::Value;

use super::schema::derived_schema;
use super::JsonMessage;
use crate::msg::BeaconPose;

/// Schema name of beacon pose channels.
pub const POSE_IN_FRAME_SCHEMA: &str = "foxglove.PoseInFrame";
/// Schema name of camera image channels.
pub const COMPRESSED_IMAGE_SCHEMA: &str = "foxglove.CompressedImage";
/// The frame id of everything in the rig frame (origin at the arm's base, z up).
pub const RIG_FRAME: &str = "rig";

/// A Foxglove time: whole seconds and nanoseconds since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "time")]
pub struct Time {
    pub sec: u64,
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the Unix epoch.
    pub fn from_ns(ns: u64) -> Self {
        Self {
            sec: ns / 1_000_000_000,
            nsec: (ns % 1_000_000_000) as u32,
        }
    }

    /// Back to nanoseconds since the Unix epoch.
    pub fn as_ns(&self) -> u64 {
        self.sec * 1_000_000_000 + u64::from(self.nsec)
    }
}

/// `foxglove.Vector3`, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "foxglove.Vector3")]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// `foxglove.Quaternion`, in Foxglove's `x, y, z, w` order.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "foxglove.Quaternion")]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[schemars(title = "foxglove.Pose")]
pub struct Pose {
    pub position: Vector3,
    pub orientation: Quaternion,
}

/// `foxglove.PoseInFrame`: a timestamped pose in a named frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct PoseInFrame {
    pub timestamp: Time,
    pub frame_id: String,
    pub pose: Pose,
}

impl PoseInFrame {
    /// The tip pose of a valid beacon pose in frame `frame_id` (usually
    /// [`RIG_FRAME`]), position converted from mm to metres. `None` when the
    /// beacon pose is not valid: its numbers are not a pose to draw.
    pub fn from_beacon(pose: &BeaconPose, frame_id: &str) -> Option<Self> {
        if !pose.valid {
            return None;
        }
        let [x, y, z] = pose.position_mm.map(|mm| mm / 1000.0);
        let [w, qx, qy, qz] = pose.quaternion_wxyz;
        Some(Self {
            timestamp: Time::from_ns(pose.stamp_ns),
            frame_id: frame_id.to_owned(),
            pose: Pose {
                position: Vector3 { x, y, z },
                orientation: Quaternion {
                    x: qx,
                    y: qy,
                    z: qz,
                    w,
                },
            },
        })
    }
}

/// `foxglove.CompressedImage`: an encoded camera frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CompressedImage {
    pub timestamp: Time,
    pub frame_id: String,
    /// The encoded image; base64 in JSON.
    #[serde(serialize_with = "to_base64", deserialize_with = "from_base64")]
    #[schemars(with = "String", extend("contentEncoding" = "base64"))]
    pub data: Vec<u8>,
    /// `jpeg`, `png`, `webp` or `avif`.
    pub format: String,
}

impl CompressedImage {
    /// A JPEG frame of camera `frame_id` captured at `stamp_ns`.
    pub fn jpeg(stamp_ns: u64, frame_id: &str, data: Vec<u8>) -> Self {
        Self {
            timestamp: Time::from_ns(stamp_ns),
            frame_id: frame_id.to_owned(),
            data,
            format: "jpeg".into(),
        }
    }
}

fn to_base64<S: Serializer>(bytes: &[u8], s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&base64::engine::general_purpose::STANDARD.encode(bytes))
}

fn from_base64<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u8>, D::Error> {
    let text = String::deserialize(d)?;
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(serde::de::Error::custom)
}

impl JsonMessage for PoseInFrame {
    const SCHEMA_NAME: &'static str = POSE_IN_FRAME_SCHEMA;

    fn json_schema() -> Value {
        derived_schema::<Self>(POSE_IN_FRAME_SCHEMA)
    }

    fn stamp_ns(&self) -> u64 {
        self.timestamp.as_ns()
    }
}

impl JsonMessage for CompressedImage {
    const SCHEMA_NAME: &'static str = COMPRESSED_IMAGE_SCHEMA;

    fn json_schema() -> Value {
        derived_schema::<Self>(COMPRESSED_IMAGE_SCHEMA)
    }

    fn stamp_ns(&self) -> u64 {
        self.timestamp.as_ns()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Spheres;

    fn beacon(valid: bool) -> BeaconPose {
        BeaconPose {
            stamp_ns: 1_700_000_000_250_000_000,
            seq: 7,
            valid,
            reason: None,
            position_mm: [12.5, -40.0, -390.0],
            quaternion_wxyz: [0.5, 0.5, -0.5, 0.5],
            euler_zyx_deg: [0.0, 0.0, 0.0],
            spheres_mm: Spheres::default(),
            reprojection_px: 0.4,
        }
    }

    #[test]
    fn pose_in_frame_has_foxglove_shape() {
        let pose = PoseInFrame::from_beacon(&beacon(true), RIG_FRAME).unwrap();
        let text = serde_json::to_string(&pose).unwrap();
        assert_eq!(
            text,
            r#"{"timestamp":{"sec":1700000000,"nsec":250000000},"frame_id":"rig","pose":{"position":{"x":0.0125,"y":-0.04,"z":-0.39},"orientation":{"x":0.5,"y":-0.5,"z":0.5,"w":0.5}}}"#
        );
        assert_eq!(PoseInFrame::json_schema()["title"], POSE_IN_FRAME_SCHEMA);
        assert_eq!(pose.stamp_ns(), 1_700_000_000_250_000_000);
    }

    #[test]
    fn an_invalid_beacon_pose_is_not_drawn() {
        assert_eq!(PoseInFrame::from_beacon(&beacon(false), RIG_FRAME), None);
    }

    #[test]
    fn compressed_image_has_foxglove_shape() {
        let image = CompressedImage::jpeg(5_000_000_001, "cam0", vec![0xff, 0xd8, 0xff, 0xd9]);
        let text = serde_json::to_string(&image).unwrap();
        assert_eq!(
            text,
            r#"{"timestamp":{"sec":5,"nsec":1},"frame_id":"cam0","data":"/9j/2Q==","format":"jpeg"}"#
        );
        let value: Value = serde_json::from_str(&text).unwrap();
        let schema = CompressedImage::json_schema();
        assert_eq!(schema["properties"]["data"]["contentEncoding"], "base64");
        let back: CompressedImage = serde_json::from_value(value).unwrap();
        assert_eq!(back, image);
    }
}
