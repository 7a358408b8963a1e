//! The rig's live scene in Foxglove's own schemas (`foxglove::schemas`), built
//! from what the rig publishes; one code path for the live viewer
//! (`paul-viz`) and the recorder's MCAP files, so a recording opens in
//! Foxglove with the same layout as the live view.
//!
//! [`SceneBuilder`] is plain and deterministic: it is fed the simulated truth,
//! beacon poses and camera blobs and answers the messages to publish, each
//! with its topic ([`SceneTopics`]):
//! - `<ns>/viz/scene` (`foxglove.SceneUpdate`, frame `rig`): the three
//!   spheres, the arm (from the simulated truth when there is one, from the
//!   measured tip otherwise) and the rig's cube;
//! - `<ns>/viz/pose` (`foxglove.PoseInFrame`): the beacon's tip pose;
//! - `<ns>/viz/transforms` (`foxglove.FrameTransforms`): `rig` → each
//!   calibrated camera, so the 3-D panel draws the cameras' frames;
//! - `<ns>/camera/<cam>/annotations` (`foxglove.ImageAnnotations`): the
//!   detected blobs as circles on that camera's image.
//!
//! A campaign file draws the measured arm at each dataset sample
//! ([`SceneBuilder::on_sample`]).
//!
//! Foxglove works in metres: the rig's millimetres are divided by 1000.
//! [`encode`] gives the protobuf bytes and schema an MCAP channel needs.

use std::path::Path;

use foxglove::schemas::{
    line_primitive, CameraCalibration, CircleAnnotation, Color, CubePrimitive, FrameTransform,
    FrameTransforms, ImageAnnotations, LinePrimitive, Point2, Point3, Pose, PoseInFrame,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, TextAnnotation, Timestamp, Vector3,
};
use foxglove::Encode;
use nalgebra::{Matrix3, UnitQuaternion, Vector3 as V3};

use crate::backbone::truth_centre_line;
use crate::calibration::{CalibError, Calibration};
use crate::config::LoadedConfig;
use crate::keys::Keys;
use crate::msg::{BeaconPose, CameraBlobs, DatasetSample, SimTruth, Spheres, Vec3};

/// The frame id of everything in the rig frame (origin at the arm's base, z up).
pub const RIG_FRAME: &str = "rig";
/// Radius of a beacon sphere, mm (the simulated rig's).
pub const SPHERE_RADIUS_MM: f64 = 10.0;
/// How long after the last simulated truth the measured pose draws the arm.
pub const TRUTH_STALE_NS: u64 = 1_000_000_000;
/// How often the camera transforms are repeated, ns.
pub const TRANSFORMS_PERIOD_NS: u64 = 1_000_000_000;

/// The topics of the scene, under the rig's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SceneTopics {
    pub scene: String,
    pub pose: String,
    pub transforms: String,
    ns: String,
}

impl SceneTopics {
    pub fn new(keys: &Keys) -> Self {
        let ns = keys.namespace().to_owned();
        Self {
            scene: format!("{ns}/viz/scene"),
            pose: format!("{ns}/viz/pose"),
            transforms: format!("{ns}/viz/transforms"),
            ns,
        }
    }

    /// `<ns>/camera/<cam>/annotations`.
    pub fn annotations(&self, cam: &str) -> String {
        format!("{}/camera/{cam}/annotations", self.ns)
    }

    /// `<ns>/camera/<cam>/calibration`.
    pub fn calibration(&self, cam: &str) -> String {
        format!("{}/camera/{cam}/calibration", self.ns)
    }
}

/// One camera's calibration as the scene needs it (from the rig's
/// calibration file, [`crate::calibration`]).
#[derive(Debug, Clone, PartialEq)]
pub struct CameraView {
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Row-major 3 × 3 intrinsic matrix.
    pub k: [f64; 9],
    pub distortion: Vec<f64>,
    /// Row-major rotation rig → camera (x_cam = R x_rig + t).
    pub rotation: [f64; 9],
    /// Translation rig → camera, mm.
    pub translation_mm: Vec3,
}

impl CameraView {
    /// The cameras of a calibration that have extrinsics (a camera not yet
    /// placed in the rig frame has nowhere to be drawn).
    pub fn placed(cal: &Calibration) -> Vec<CameraView> {
        cal.cameras
            .iter()
            .filter_map(|c| {
                let e = c.extrinsics.as_ref()?;
                Some(CameraView {
                    name: c.name.clone(),
                    width: c.image_width,
                    height: c.image_height,
                    k: flat(&c.camera_matrix),
                    distortion: c.distortion.clone(),
                    rotation: flat(&e.rotation),
                    translation_mm: e.translation_mm,
                })
            })
            .collect()
    }
}

fn flat(m: &[[f64; 3]; 3]) -> [f64; 9] {
    std::array::from_fn(|i| m[i / 3][i % 3])
}

/// The placed cameras of the calibration file at `path` (see
/// [`CameraView::placed`]); a missing or malformed file is an error naming
/// the field.
pub fn read_calibration(path: &Path) -> Result<Vec<CameraView>, CalibError> {
    Ok(CameraView::placed(&Calibration::load(path)?))
}

/// What the scene draws of the rig, from the rig file.
#[derive(Debug, Clone, PartialEq)]
pub struct RigGeometry {
    pub cube_side_mm: f64,
    pub connector_length_mm: f64,
    pub sphere_radius_mm: f64,
}

impl Default for RigGeometry {
    fn default() -> Self {
        Self {
            cube_side_mm: 500.0,
            connector_length_mm: 20.0,
            sphere_radius_mm: SPHERE_RADIUS_MM,
        }
    }
}

impl RigGeometry {
    /// The geometry of the rig file's `[sim]` section, or the paper's.
    pub fn from_config(cfg: &LoadedConfig) -> Self {
        let mut g = Self::default();
        if let Some(sim) = &cfg.rig.sim {
            g.cube_side_mm = sim.cube_side_mm;
            g.connector_length_mm = sim.connector_length_mm;
        }
        g
    }
}

/// One message of the scene, typed.
#[derive(Debug, Clone, PartialEq)]
pub enum SceneMessage {
    Scene(SceneUpdate),
    Pose(PoseInFrame),
    Transforms(FrameTransforms),
    Annotations(ImageAnnotations),
    Calibration(CameraCalibration),
}

/// A message of the scene and where it goes.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOutput {
    pub topic: String,
    /// The instant the message describes, ns since the Unix epoch.
    pub stamp_ns: u64,
    pub message: SceneMessage,
}

/// An MCAP-ready message: Foxglove's schema, its encoding and the bytes.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Vec<u8>,
    pub message_encoding: String,
    pub data: Vec<u8>,
}

fn encode_one<T: Encode>(msg: &T) -> Option<Encoded> {
    let schema = T::get_schema()?;
    let mut data = Vec::with_capacity(msg.encoded_len().unwrap_or(256));
    msg.encode(&mut data).ok()?;
    Some(Encoded {
        schema_name: schema.name,
        schema_encoding: schema.encoding,
        schema_data: schema.data.into_owned(),
        message_encoding: T::get_message_encoding(),
        data,
    })
}

/// The bytes and schema of a scene message as Foxglove's SDK would log it.
pub fn encode(message: &SceneMessage) -> Option<Encoded> {
    match message {
        SceneMessage::Scene(m) => encode_one(m),
        SceneMessage::Pose(m) => encode_one(m),
        SceneMessage::Transforms(m) => encode_one(m),
        SceneMessage::Annotations(m) => encode_one(m),
        SceneMessage::Calibration(m) => encode_one(m),
    }
}

/// A Foxglove timestamp from ns since the Unix epoch.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new(
        (ns / 1_000_000_000).min(u64::from(u32::MAX)) as u32,
        (ns % 1_000_000_000) as u32,
    )
}

fn metres(p: Vec3) -> Vector3 {
    Vector3 {
        x: p[0] / 1000.0,
        y: p[1] / 1000.0,
        z: p[2] / 1000.0,
    }
}

fn point(p: Vec3) -> Point3 {
    Point3 {
        x: p[0] / 1000.0,
        y: p[1] / 1000.0,
        z: p[2] / 1000.0,
    }
}

fn identity() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

/// The colour a sphere (or blob) of that name is drawn in.
pub fn sphere_color(name: &str) -> Color {
    match name {
        "red" => color(0.9, 0.1, 0.1, 1.0),
        "green" => color(0.1, 0.8, 0.2, 1.0),
        "blue" => color(0.15, 0.3, 0.95, 1.0),
        _ => color(0.8, 0.8, 0.8, 1.0),
    }
}

/// Points drawn along each segment's arc.
const ARC_POINTS: usize = 9;

/// Points of the arm's backbone from each segment's bend (the one
/// [`crate::backbone`] the simulator's body follows), base first, then the
/// beacon's green sphere, mm.
pub fn backbone_mm(truth: &SimTruth, geometry: &RigGeometry) -> Vec<Vec3> {
    let mut points = truth_centre_line(geometry.connector_length_mm, &truth.segments, ARC_POINTS);
    points.push(truth.spheres_mm.green);
    points
}

/// Builds the scene from what the rig publishes (see the module doc).
#[derive(Debug, Clone)]
pub struct SceneBuilder {
    topics: SceneTopics,
    geometry: RigGeometry,
    cameras: Vec<CameraView>,
    last_truth_ns: Option<u64>,
    last_transforms_ns: Option<u64>,
}

impl SceneBuilder {
    pub fn new(keys: &Keys, geometry: RigGeometry, cameras: Vec<CameraView>) -> Self {
        Self {
            topics: SceneTopics::new(keys),
            geometry,
            cameras,
            last_truth_ns: None,
            last_transforms_ns: None,
        }
    }

    /// The builder of a rig file: its geometry and its calibration's cameras
    /// (none when the file is missing or unreadable; the reason is returned).
    pub fn from_config(cfg: &LoadedConfig) -> (Self, Option<CalibError>) {
        let keys = Keys::new(cfg.rig.rig.namespace.clone());
        let (cameras, problem) = match &cfg.rig.calibration.file {
            Some(f) => match read_calibration(&cfg.resolve(f)) {
                Ok(c) => (c, None),
                Err(e) => (Vec::new(), Some(e)),
            },
            None => (Vec::new(), None),
        };
        (
            Self::new(&keys, RigGeometry::from_config(cfg), cameras),
            problem,
        )
    }

    pub fn topics(&self) -> &SceneTopics {
        &self.topics
    }

    pub fn cameras(&self) -> &[CameraView] {
        &self.cameras
    }

    /// The scene of a simulated truth (it draws the arm from now on), and the
    /// camera transforms when they are due.
    pub fn on_truth(&mut self, truth: &SimTruth) -> Vec<SceneOutput> {
        self.last_truth_ns = Some(truth.stamp_ns);
        let arm = backbone_mm(truth, &self.geometry);
        let mut out = vec![self.scene(truth.stamp_ns, &truth.spheres_mm, &arm, "truth")];
        out.extend(self.transforms_due(truth.stamp_ns));
        out
    }

    /// The pose of a beacon pose, and the scene drawn from it when no
    /// simulated truth came in the last [`TRUTH_STALE_NS`]; nothing for an
    /// invalid pose.
    pub fn on_pose(&mut self, pose: &BeaconPose) -> Vec<SceneOutput> {
        if !pose.valid {
            return Vec::new();
        }
        let [w, x, y, z] = pose.quaternion_wxyz;
        let mut out = vec![SceneOutput {
            topic: self.topics.pose.clone(),
            stamp_ns: pose.stamp_ns,
            message: SceneMessage::Pose(PoseInFrame {
                timestamp: Some(timestamp(pose.stamp_ns)),
                frame_id: RIG_FRAME.into(),
                pose: Some(Pose {
                    position: Some(metres(pose.position_mm)),
                    orientation: Some(Quaternion { x, y, z, w }),
                }),
            }),
        }];
        let truth_fresh = self
            .last_truth_ns
            .is_some_and(|t| pose.stamp_ns.saturating_sub(t) < TRUTH_STALE_NS);
        if !truth_fresh {
            let arm = vec![[0.0, 0.0, 0.0], pose.position_mm];
            out.push(self.scene(pose.stamp_ns, &pose.spheres_mm, &arm, "measured"));
            out.extend(self.transforms_due(pose.stamp_ns));
        }
        out
    }

    /// The measured pose and scene of one dataset sample (a campaign file
    /// draws the arm at each settled sample).
    pub fn on_sample(&mut self, sample: &DatasetSample) -> Vec<SceneOutput> {
        self.on_pose(&BeaconPose {
            stamp_ns: sample.stamp_ns,
            seq: sample.index,
            valid: true,
            reason: None,
            position_mm: sample.position_mm,
            quaternion_wxyz: sample.quaternion_wxyz,
            euler_zyx_deg: sample.euler_zyx_deg,
            spheres_mm: sample.spheres_mm,
            reprojection_px: sample.reprojection_px,
        })
    }

    /// The blobs of one camera frame as circles (and labels) on its image.
    pub fn on_blobs(&self, blobs: &CameraBlobs) -> SceneOutput {
        let ts = timestamp(blobs.stamp_ns);
        let circles = blobs
            .blobs
            .iter()
            .map(|b| CircleAnnotation {
                timestamp: Some(ts),
                position: Some(Point2 { x: b.u, y: b.v }),
                diameter: 2.0 * b.radius_px,
                thickness: 3.0,
                fill_color: Some(color(0.0, 0.0, 0.0, 0.0)),
                outline_color: Some(sphere_color(&b.color)),
                metadata: Vec::new(),
            })
            .collect();
        let texts = blobs
            .blobs
            .iter()
            .map(|b| TextAnnotation {
                timestamp: Some(ts),
                position: Some(Point2 {
                    x: b.u + b.radius_px + 4.0,
                    y: b.v,
                }),
                text: format!("{} {:.2}", b.color, b.score),
                font_size: 24.0,
                text_color: Some(sphere_color(&b.color)),
                background_color: Some(color(0.0, 0.0, 0.0, 0.5)),
                metadata: Vec::new(),
            })
            .collect();
        SceneOutput {
            topic: self.topics.annotations(&blobs.cam),
            stamp_ns: blobs.stamp_ns,
            message: SceneMessage::Annotations(ImageAnnotations {
                timestamp: Some(ts),
                circles,
                points: Vec::new(),
                texts,
                metadata: Vec::new(),
            }),
        }
    }

    /// `rig` → camera for every calibrated camera, and each camera's
    /// intrinsics (so the 3-D panel draws its frustum); nothing without a
    /// calibration.
    pub fn transforms(&self, stamp_ns: u64) -> Vec<SceneOutput> {
        if self.cameras.is_empty() {
            return Vec::new();
        }
        let ts = timestamp(stamp_ns);
        let transforms = self
            .cameras
            .iter()
            .map(|c| {
                let r = Matrix3::from_row_slice(&c.rotation);
                let t = V3::from_row_slice(&c.translation_mm);
                // Camera pose in the rig: R^T, and its centre -R^T t.
                let rt = r.transpose();
                let centre = -(rt * t);
                let q = UnitQuaternion::from_matrix(&rt);
                FrameTransform {
                    timestamp: Some(ts),
                    parent_frame_id: RIG_FRAME.into(),
                    child_frame_id: c.name.clone(),
                    translation: Some(metres([centre.x, centre.y, centre.z])),
                    rotation: Some(Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    }),
                }
            })
            .collect();
        let mut out = vec![SceneOutput {
            topic: self.topics.transforms.clone(),
            stamp_ns,
            message: SceneMessage::Transforms(FrameTransforms { transforms }),
        }];
        for c in &self.cameras {
            let k = c.k;
            out.push(SceneOutput {
                topic: self.topics.calibration(&c.name),
                stamp_ns,
                message: SceneMessage::Calibration(CameraCalibration {
                    timestamp: Some(ts),
                    frame_id: c.name.clone(),
                    width: c.width,
                    height: c.height,
                    distortion_model: "plumb_bob".into(),
                    d: c.distortion.clone(),
                    k: k.to_vec(),
                    r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                    p: vec![
                        k[0], k[1], k[2], 0.0, k[3], k[4], k[5], 0.0, 0.0, 0.0, 1.0, 0.0,
                    ],
                }),
            });
        }
        out
    }

    fn transforms_due(&mut self, stamp_ns: u64) -> Vec<SceneOutput> {
        let due = self
            .last_transforms_ns
            .is_none_or(|t| stamp_ns.saturating_sub(t) >= TRANSFORMS_PERIOD_NS || stamp_ns < t);
        if !due {
            return Vec::new();
        }
        self.last_transforms_ns = Some(stamp_ns);
        self.transforms(stamp_ns)
    }

    fn scene(
        &self,
        stamp_ns: u64,
        spheres: &Spheres,
        arm_mm: &[Vec3],
        source: &str,
    ) -> SceneOutput {
        let ts = timestamp(stamp_ns);
        let d = 2.0 * self.geometry.sphere_radius_mm / 1000.0;
        let sphere = |name: &str, at: Vec3| SpherePrimitive {
            pose: Some(Pose {
                position: Some(metres(at)),
                orientation: Some(identity()),
            }),
            size: Some(Vector3 { x: d, y: d, z: d }),
            color: Some(sphere_color(name)),
        };
        let entity = |id: &str| SceneEntity {
            timestamp: Some(ts),
            frame_id: RIG_FRAME.into(),
            id: id.into(),
            frame_locked: true,
            metadata: vec![foxglove::schemas::KeyValuePair {
                key: "source".into(),
                value: source.into(),
            }],
            ..Default::default()
        };
        let mut beacon = entity("beacon");
        beacon.spheres = vec![
            sphere("green", spheres.green),
            sphere("red", spheres.red),
            sphere("blue", spheres.blue),
        ];
        let mut arm = entity("arm");
        arm.lines = vec![LinePrimitive {
            r#type: line_primitive::Type::LineStrip as i32,
            pose: Some(Pose {
                position: Some(Vector3::default()),
                orientation: Some(identity()),
            }),
            thickness: 0.045,
            scale_invariant: false,
            points: arm_mm.iter().map(|p| point(*p)).collect(),
            color: Some(color(0.85, 0.85, 0.8, 0.6)),
            colors: Vec::new(),
            indices: Vec::new(),
        }];
        let mut cube = entity("cube");
        let s = self.geometry.cube_side_mm;
        let h = s / 2.0;
        let corners = |z: f64| [[-h, -h, z], [h, -h, z], [h, h, z], [-h, h, z]];
        let (top, bottom) = (corners(0.0), corners(-s));
        let mut edges = Vec::new();
        for i in 0..4 {
            let j = (i + 1) % 4;
            edges.extend([top[i], top[j], bottom[i], bottom[j], top[i], bottom[i]]);
        }
        cube.lines = vec![LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            pose: Some(Pose {
                position: Some(Vector3::default()),
                orientation: Some(identity()),
            }),
            thickness: 0.02,
            scale_invariant: false,
            points: edges.into_iter().map(point).collect(),
            color: Some(color(0.6, 0.6, 0.65, 1.0)),
            colors: Vec::new(),
            indices: Vec::new(),
        }];
        // The mounting plate the arm hangs from.
        cube.cubes = vec![CubePrimitive {
            pose: Some(Pose {
                position: Some(metres([0.0, 0.0, 5.0])),
                orientation: Some(identity()),
            }),
            size: Some(Vector3 {
                x: 0.12,
                y: 0.12,
                z: 0.01,
            }),
            color: Some(color(0.4, 0.4, 0.45, 1.0)),
        }];
        SceneOutput {
            topic: self.topics.scene.clone(),
            stamp_ns,
            message: SceneMessage::Scene(SceneUpdate {
                deletions: Vec::new(),
                entities: vec![beacon, arm, cube],
            }),
        }
    }
}

#[cfg(test)]
mod tests;
