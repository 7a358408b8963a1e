//! A calibration checkerboard (11 × 8 squares of 20 mm, so 10 × 7 inner
//! corners, printed on white paper with a one-square margin), rendered
//! through a camera by inverse mapping: the board coordinates of every pixel
//! corner in the board's bounding box are found by undistorting and
//! back-projecting onto the board plane, and each pixel is coloured by
//! 4 × 4 supersampling inside that quad. Ground-truth inner-corner pixels
//! come from projecting the corners with the same camera model.
//!
//! Board frame (OpenCV's usual object points): origin at the first inner
//! corner, x along the 10 corners of a row, y along the 7 rows, z into the
//! board; the pattern is printed on the −z face, so a camera sees it when
//! the board's z axis points away from the camera.

use nalgebra::{Matrix3, Rotation3, Unit, Vector3};

use super::camera::{Camera, FIELD_MARGIN};
use super::draw::{Bgr, Canvas};
use super::RenderError;
use paul_common::msg::BoardTruth;

/// Supersamples per pixel side.
const SS: usize = 4;
/// Paper white, black ink, the board's cardboard back (B G R).
const WHITE: Bgr = [205.0, 208.0, 210.0];
const BLACK: Bgr = [28.0, 28.0, 30.0];
const BACK: Bgr = [90.0, 110.0, 125.0];

/// A checkerboard's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkerboard {
    /// Squares along the board's x axis.
    pub squares_x: usize,
    /// Squares along its y axis.
    pub squares_y: usize,
    /// Side of a square, mm.
    pub square_mm: f64,
    /// White paper around the squares, mm.
    pub margin_mm: f64,
}

impl Default for Checkerboard {
    /// The rig's board: 11 × 8 squares of 20 mm, 20 mm margin.
    fn default() -> Self {
        Checkerboard {
            squares_x: 11,
            squares_y: 8,
            square_mm: 20.0,
            margin_mm: 20.0,
        }
    }
}

/// Where a board is: board → rig, `p_rig = R p_board + t` (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardPose {
    pub rotation: Rotation3<f64>,
    pub translation: [f64; 3],
}

/// What a camera sees of a rendered board.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardView {
    /// Inner corners' true pixel positions (`cv::projectPoints` of the
    /// object points), in the order of [`Checkerboard::object_points`].
    /// Entries behind the camera are NaN.
    pub corners_px: Vec<[f64; 2]>,
    /// The printed face is toward the camera and every inner corner is in
    /// the image (so a detector should find the board).
    pub all_visible: bool,
}

impl BoardPose {
    /// A pose from a rotation and a translation.
    pub fn new(rotation: Rotation3<f64>, translation: [f64; 3]) -> BoardPose {
        BoardPose {
            rotation,
            translation,
        }
    }

    /// A board whose centre is at `centre` (rig frame, mm), facing `camera`
    /// squarely (its x axis along the image's right, y along its down), then
    /// tilted by `tilt_deg[0]` about its x axis, `tilt_deg[1]` about its y
    /// axis and rolled by `roll_deg` about its normal: the usual way to vary
    /// calibration views.
    pub fn facing(
        board: &Checkerboard,
        camera: &Camera,
        centre: [f64; 3],
        tilt_deg: [f64; 2],
        roll_deg: f64,
    ) -> BoardPose {
        let r_cam = camera.rotation_matrix().transpose();
        let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), tilt_deg[0].to_radians())
            * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt_deg[1].to_radians())
            * Rotation3::from_axis_angle(&Vector3::z_axis(), roll_deg.to_radians());
        let rotation = Rotation3::from_matrix_unchecked(r_cam) * tilt;
        let [mx, my] = board.centre();
        let t = Vector3::from(centre) - rotation * Vector3::new(mx, my, 0.0);
        BoardPose::new(rotation, t.into())
    }

    /// Rejects a non-finite pose.
    pub fn validate(&self) -> Result<(), RenderError> {
        let m = self.rotation.matrix();
        if m.iter()
            .chain(self.translation.iter())
            .all(|v| v.is_finite())
        {
            Ok(())
        } else {
            Err(RenderError::BadScene("board pose is not finite".into()))
        }
    }

    /// A board-frame point in the rig frame.
    pub fn to_rig(&self, p: [f64; 3]) -> [f64; 3] {
        (self.rotation * Vector3::from(p) + Vector3::from(self.translation)).into()
    }
}

impl Checkerboard {
    /// Inner corners per row and number of rows: OpenCV's `patternSize`.
    pub fn pattern_size(&self) -> (usize, usize) {
        (self.squares_x - 1, self.squares_y - 1)
    }

    /// The inner corners in the board frame (z = 0), row by row: OpenCV's
    /// `objectPoints` for this board.
    pub fn object_points(&self) -> Vec<[f64; 3]> {
        let (nx, ny) = self.pattern_size();
        let s = self.square_mm;
        (0..ny)
            .flat_map(|j| (0..nx).map(move |i| [i as f64 * s, j as f64 * s, 0.0]))
            .collect()
    }

    /// The centre of the squares, board frame.
    pub fn centre(&self) -> [f64; 2] {
        let (nx, ny) = self.pattern_size();
        [
            (nx - 1) as f64 * self.square_mm / 2.0,
            (ny - 1) as f64 * self.square_mm / 2.0,
        ]
    }

    /// The paper's extent `[xmin, xmax, ymin, ymax]`, board frame.
    fn paper(&self) -> [f64; 4] {
        let lo = -self.square_mm - self.margin_mm;
        let hx = (self.squares_x - 1) as f64 * self.square_mm + self.margin_mm;
        let hy = (self.squares_y - 1) as f64 * self.square_mm + self.margin_mm;
        [lo, hx, lo, hy]
    }

    /// The printed colour at board coordinates, or `None` off the paper.
    fn colour_at(&self, bx: f64, by: f64) -> Option<Bgr> {
        let [x0, x1, y0, y1] = self.paper();
        if !(bx >= x0 && bx < x1 && by >= y0 && by < y1) {
            return None;
        }
        let sx = ((bx + self.square_mm) / self.square_mm).floor();
        let sy = ((by + self.square_mm) / self.square_mm).floor();
        let on_squares =
            sx >= 0.0 && sy >= 0.0 && sx < self.squares_x as f64 && sy < self.squares_y as f64;
        let black = on_squares && (sx as i64 + sy as i64) % 2 == 0;
        Some(if black { BLACK } else { WHITE })
    }

    /// True inner-corner pixels and whether the board is fully seen.
    pub fn view(&self, camera: &Camera, pose: &BoardPose) -> BoardView {
        let corners_px: Vec<[f64; 2]> = self
            .object_points()
            .into_iter()
            .map(|p| camera.project(pose.to_rig(p)).unwrap_or([f64::NAN; 2]))
            .collect();
        let seen = |p: [f64; 3]| {
            camera
                .project_in_field(pose.to_rig(p))
                .is_some_and(|c| camera.in_image(c))
        };
        let all_visible = self.faces(camera, pose) && self.object_points().into_iter().all(seen);
        BoardView {
            corners_px,
            all_visible,
        }
    }

    /// Whether the printed (−z) face is toward the camera.
    fn faces(&self, camera: &Camera, pose: &BoardPose) -> bool {
        let (o, _, _, n) = board_in_camera(camera, pose);
        n.dot(&o) > 0.0
    }

    /// Draws the board onto `canvas` through `camera`.
    pub fn draw(&self, canvas: &mut Canvas, camera: &Camera, pose: &BoardPose) {
        let Some((x0, x1, y0, y1)) = self.pixel_box(camera, pose, canvas) else {
            return;
        };
        let (o, ax, ay, n) = board_in_camera(camera, pose);
        let front = n.dot(&o) > 0.0;
        let n_o = n.dot(&o);
        // Board coordinates of pixel corners (x − ½, y − ½), row by row.
        let corner = |u: f64, v: f64| -> Option<[f64; 2]> {
            let d = Vector3::from(camera.pixel_ray(u, v));
            let den = n.dot(&d);
            if den.abs() < 1e-12 {
                return None;
            }
            let s = n_o / den;
            if s <= 0.0 {
                return None;
            }
            let p = d * s - o;
            Some([ax.dot(&p), ay.dot(&p)])
        };
        let row = |y: usize| -> Vec<Option<[f64; 2]>> {
            (x0..=x1)
                .map(|x| corner(x as f64 - 0.5, y as f64 - 0.5))
                .collect()
        };
        let mut top = row(y0);
        for y in y0..y1 {
            let bottom = row(y + 1);
            for x in x0..x1 {
                let k = x - x0;
                let (Some(a), Some(b), Some(c), Some(d)) =
                    (top[k], top[k + 1], bottom[k], bottom[k + 1])
                else {
                    continue;
                };
                if let Some((colour, cover)) = self.pixel(a, b, c, d, front) {
                    canvas.blend(x, y, colour, cover);
                }
            }
            top = bottom;
        }
    }

    /// Mean colour and paper coverage of a pixel whose corners map to board
    /// points `a` (top left), `b` (top right), `c`, `d` (bottom left, right).
    fn pixel(
        &self,
        a: [f64; 2],
        b: [f64; 2],
        c: [f64; 2],
        d: [f64; 2],
        front: bool,
    ) -> Option<(Bgr, f32)> {
        let mut sum = [0.0f32; 3];
        let mut hits = 0usize;
        for sy in 0..SS {
            let ty = (sy as f64 + 0.5) / SS as f64;
            for sx in 0..SS {
                let tx = (sx as f64 + 0.5) / SS as f64;
                let bx = bilerp(a[0], b[0], c[0], d[0], tx, ty);
                let by = bilerp(a[1], b[1], c[1], d[1], tx, ty);
                if let Some(col) = self.colour_at(bx, by) {
                    let col = if front { col } else { BACK };
                    for k in 0..3 {
                        sum[k] += col[k];
                    }
                    hits += 1;
                }
            }
        }
        (hits > 0).then(|| {
            let n = hits as f32;
            (sum.map(|s| s / n), n / (SS * SS) as f32)
        })
    }

    /// Pixel box `[x0, x1) × [y0, y1)` around the paper's projection (its
    /// outline sampled finely, so curved edges are covered), or the whole
    /// image when part of the paper is behind the camera or out of the lens's
    /// field.
    fn pixel_box(
        &self,
        camera: &Camera,
        pose: &BoardPose,
        canvas: &Canvas,
    ) -> Option<(usize, usize, usize, usize)> {
        let [x0, x1, y0, y1] = self.paper();
        let (w, h) = (canvas.width as f64, canvas.height as f64);
        let mut b = [f64::MAX, f64::MIN, f64::MAX, f64::MIN];
        let field = FIELD_MARGIN * camera.field_radius();
        const N: usize = 32;
        for k in 0..=N {
            let t = k as f64 / N as f64;
            let (xs, ys) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
            for p in [[xs, y0], [xs, y1], [x0, ys], [x1, ys]] {
                let pc = camera.to_camera(pose.to_rig([p[0], p[1], 0.0]));
                match camera.project_camera_in_field(pc, field) {
                    Some(px) => {
                        b = [
                            b[0].min(px[0]),
                            b[1].max(px[0]),
                            b[2].min(px[1]),
                            b[3].max(px[1]),
                        ];
                    }
                    None => b = [0.0, w, 0.0, h],
                }
            }
        }
        let bx0 = (b[0] - 2.0).floor().max(0.0);
        let bx1 = (b[1] + 2.0).ceil().min(w);
        let by0 = (b[2] - 2.0).floor().max(0.0);
        let by1 = (b[3] + 2.0).ceil().min(h);
        (bx0 < bx1 && by0 < by1).then_some((bx0 as usize, bx1 as usize, by0 as usize, by1 as usize))
    }
}

/// The board's origin, x and y axes and normal in the camera frame.
fn board_in_camera(
    camera: &Camera,
    pose: &BoardPose,
) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let r: Matrix3<f64> = camera.rotation_matrix() * pose.rotation.matrix();
    let o = Vector3::from(camera.to_camera(pose.translation));
    let axis = |i: usize| Unit::new_normalize(r.column(i).into_owned()).into_inner();
    (o, axis(0), axis(1), axis(2))
}

fn bilerp(a: f64, b: f64, c: f64, d: f64, tx: f64, ty: f64) -> f64 {
    let top = a + tx * (b - a);
    let bottom = c + tx * (d - c);
    top + ty * (bottom - top)
}

impl From<BoardTruth> for BoardPose {
    fn from(b: BoardTruth) -> BoardPose {
        let q = paul_common::geometry::quat_from_wxyz(b.quaternion_wxyz);
        BoardPose::new(q.to_rotation_matrix(), b.translation_mm)
    }
}

impl From<BoardPose> for BoardTruth {
    fn from(p: BoardPose) -> BoardTruth {
        let q = nalgebra::UnitQuaternion::from_rotation_matrix(&p.rotation);
        BoardTruth {
            quaternion_wxyz: paul_common::geometry::quat_wxyz(&q),
            translation_mm: p.translation,
        }
    }
}

impl Checkerboard {
    /// The board held in front of `camera`: its centre `distance_mm` along
    /// the camera's axis, shifted `offset_mm` (right, down) across the view,
    /// tilted `tilt_deg` and turned `spin_deg` in its plane.
    pub fn in_front_of(
        &self,
        camera: &Camera,
        distance_mm: f64,
        offset_mm: [f64; 2],
        tilt_deg: [f64; 2],
        spin_deg: f64,
    ) -> BoardPose {
        let eye = Vector3::from(camera.centre());
        let axis = Vector3::from(camera.dir_to_rig([0.0, 0.0, 1.0]));
        let right = Vector3::from(camera.dir_to_rig([1.0, 0.0, 0.0]));
        let down = Vector3::from(camera.dir_to_rig([0.0, 1.0, 0.0]));
        let centre = eye + axis * distance_mm + right * offset_mm[0] + down * offset_mm[1];
        BoardPose::facing(self, camera, centre.into(), tilt_deg, spin_deg)
    }

    /// The calibration mark: the board on a stand at `aim` (the cameras'
    /// common aim point), facing the cameras' mean eye, in view of all.
    pub fn on_mark(&self, cameras: &[Camera], aim: [f64; 3]) -> BoardPose {
        let centre = Vector3::from(aim);
        let mean_eye = cameras
            .iter()
            .map(|c| Vector3::from(c.centre()))
            .sum::<Vector3<f64>>()
            / cameras.len().max(1) as f64;
        let z = -(mean_eye - centre).normalize();
        let x = Vector3::z().cross(&z).normalize();
        let y = z.cross(&x);
        let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
        let [mx, my] = self.centre();
        let t = centre - r * Vector3::new(mx, my, 0.0);
        BoardPose::new(r, t.into())
    }
}
