//! The simulated rig's default cameras and the geometry of its frame.
//!
//! As in the paper, two cameras outside the 500 mm cube give two roughly
//! orthogonal views of the arm (one mostly along −x, one mostly along −y,
//! both slightly above the workspace looking a little down). Each sees the
//! whole arm from its base (z = 0) to below the lowest tip position
//! (z ≈ −400 mm) over ±150 mm in x and y, and most of the cube's frame.
//! Their intrinsics and distortion differ a little, like two real webcams.

use super::camera::{Camera, Distortion, Intrinsics};

/// Default image width, pixels.
pub const DEFAULT_WIDTH: u32 = 1920;
/// Default image height, pixels.
pub const DEFAULT_HEIGHT: u32 = 1080;
/// Edge of the rig's cube frame, mm. The rig frame's origin is the centre of
/// its top face (where the arm's base is); the cube spans z ∈ [−500, 0].
pub const CUBE_MM: f64 = 500.0;
/// The point both default cameras aim at, mm (the middle of the arm's reach).
pub const AIM_POINT: [f64; 3] = [0.0, 0.0, -220.0];

/// The default camera `index` (0 or 1), or `None` for another index.
pub fn default_camera(index: usize) -> Option<Camera> {
    let (eye, intrinsics, distortion) = match index {
        0 => (
            [950.0, -250.0, -150.0],
            Intrinsics {
                fx: 1400.0,
                fy: 1401.5,
                cx: 961.3,
                cy: 538.2,
            },
            Distortion {
                k1: -0.12,
                k2: 0.09,
                p1: 0.0008,
                p2: -0.0005,
                k3: -0.02,
            },
        ),
        1 => (
            [250.0, 950.0, -160.0],
            Intrinsics {
                fx: 1380.0,
                fy: 1382.0,
                cx: 955.8,
                cy: 544.1,
            },
            Distortion {
                k1: -0.09,
                k2: 0.06,
                p1: -0.0004,
                p2: 0.0007,
                k3: -0.01,
            },
        ),
        _ => return None,
    };
    let cam = Camera::look_at(
        eye,
        AIM_POINT,
        [0.0, 0.0, 1.0],
        (DEFAULT_WIDTH, DEFAULT_HEIGHT),
        intrinsics,
        distortion,
    )
    .expect("the default camera poses are valid");
    Some(cam)
}

/// Both default cameras, in order.
pub fn default_cameras() -> [Camera; 2] {
    [0, 1].map(|i| default_camera(i).expect("index 0 and 1 exist"))
}
