//! The simulated rig's virtual cameras (DESIGN §5, §7): a pinhole camera with
//! OpenCV's distortion model, a fast BGR8 frame renderer for the beacon's
//! glowing spheres, the arm body, static background clutter and sensor noise,
//! and a checkerboard renderer with ground-truth corners for calibration.
//!
//! Pure Rust, no OpenCV. Frames are laid out like a `CV_8UC3` `Mat`, so the
//! camera service runs the same detector on simulated and real frames.
//!
//! Typical use: one [`CameraRenderer`] per camera, built once (it precomputes
//! the background and the noise table), then [`CameraRenderer::render_into`]
//! every frame with a [`Scene`] built from the simulator's truth.
//!
//! ```
//! use paul_twin::render::{default_cameras, demo_arm, CameraRenderer, Frame, RenderParams, Scene, SphereColor};
//!
//! let cam = default_cameras()[0].clone();
//! let renderer = CameraRenderer::new(cam, RenderParams::with_seed(1)).unwrap();
//! let (backbone, spheres) = demo_arm(30.0, 45.0);
//! let mut scene = Scene::new(spheres, [255, 255, 255], &backbone);
//! scene.occluded = &[SphereColor::Blue]; // hidden from this camera
//! let mut frame = Frame::new(0, 0);
//! renderer.render_into(&scene, 0, &mut frame).unwrap();
//! assert_eq!(frame.data.len(), 1920 * 1080 * 3);
//! let green_px = renderer.camera().project(spheres.green).unwrap();
//! assert!(renderer.camera().in_image(green_px));
//! ```

mod background;
mod camera;
mod checkerboard;
mod demo;
mod draw;
mod drawlist;
mod frame;
mod noise;
mod presets;
mod renderer;
mod scene;

#[cfg(test)]
mod tests;

pub use camera::{Camera, Distortion, Intrinsics, FIELD_MARGIN};
pub use checkerboard::{BoardPose, BoardView, Checkerboard};
pub use demo::demo_arm;
pub use frame::Frame;
pub use presets::{
    default_camera, default_cameras, AIM_POINT, CUBE_MM, DEFAULT_HEIGHT, DEFAULT_WIDTH,
};
pub use renderer::{CameraRenderer, RenderParams};
pub use scene::{occluded_for, sphere_bgr, Scene, SphereColor, BODY_RADIUS_MM, SPHERE_RADIUS_MM};

/// What can go wrong building a camera or rendering.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// A camera's parameters are unusable.
    #[error("bad camera: {0}")]
    BadCamera(String),
    /// A scene or board input is unusable (non-finite, negative radius, …).
    #[error("bad scene: {0}")]
    BadScene(String),
    /// A render parameter is out of its range.
    #[error("bad render parameter {name}: {detail}")]
    BadParam { name: &'static str, detail: String },
}
