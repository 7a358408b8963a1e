//! Camera calibration from checkerboard images, the way a lab does it:
//! intrinsics from many views of the board (`calibrateCamera`, refused when
//! clearly bad), extrinsics from one view of the board at a known place in
//! the rig frame (`solvePnP`). Only images go in: nothing here knows how the
//! images were made (a real camera or the simulator's renderer).

use nalgebra::{Matrix3, Rotation3, Vector3};
use opencv::calib3d::{
    calibrate_camera, find_chessboard_corners, project_points_def, rodrigues, solve_pnp,
    CALIB_CB_ADAPTIVE_THRESH, CALIB_CB_NORMALIZE_IMAGE, SOLVEPNP_ITERATIVE,
};
use opencv::core::{
    no_array, Mat, MatTraitConst, Point2f, Point3f, Size, TermCriteria, TermCriteria_Type, Vec3b,
    Vector, CV_64F,
};
use opencv::imgproc::{corner_sub_pix, cvt_color_def, COLOR_BGR2GRAY};

use paul_common::calibration::{utc_now, CameraCalibration, Extrinsics, MIN_VIEWS};

/// The calibration board: inner corners per row and per column, square side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    pub cols: usize,
    pub rows: usize,
    pub square_mm: f64,
}

impl Default for Board {
    /// The paper's board: 11 × 8 squares of 20 mm, so 10 × 7 inner corners.
    fn default() -> Self {
        Board {
            cols: 10,
            rows: 7,
            square_mm: 20.0,
        }
    }
}

impl Board {
    /// Inner corners in the board frame (z = 0), row by row: OpenCV's
    /// object points, origin at the first inner corner.
    pub fn object_points(&self) -> Vec<[f64; 3]> {
        let s = self.square_mm;
        (0..self.rows)
            .flat_map(|j| (0..self.cols).map(move |i| [i as f64 * s, j as f64 * s, 0.0]))
            .collect()
    }

    fn object_vector(&self) -> Vector<Point3f> {
        self.object_points()
            .iter()
            .map(|p| Point3f::new(p[0] as f32, p[1] as f32, p[2] as f32))
            .collect()
    }
}

/// Why a calibration failed or was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrateError {
    #[error("OpenCV: {0}")]
    OpenCv(String),
    #[error("the image is {got} bytes; a {width}x{height} BGR8 image has {want}")]
    BadImage {
        width: u32,
        height: u32,
        got: usize,
        want: usize,
    },
    #[error("only {got} views with the whole board found; at least {need} are needed (show the board at more places and angles)")]
    TooFewViews { got: usize, need: usize },
    #[error("refused: {0}")]
    Refused(String),
    #[error("the board was not found in the image of {0}: it must be whole in view")]
    NoBoard(String),
}

impl From<opencv::Error> for CalibrateError {
    fn from(e: opencv::Error) -> Self {
        CalibrateError::OpenCv(e.message)
    }
}

/// An intrinsic calibration with a larger RMS reprojection error is refused, px.
pub const MAX_RMS_PX: f64 = 1.0;

/// The board's inner corners in a BGR8 image (`width * height * 3` bytes),
/// refined to sub-pixel, in [`Board::object_points`] order; `None` when the
/// whole board is not in view.
pub fn find_corners(
    board: &Board,
    bgr: &[u8],
    width: u32,
    height: u32,
) -> Result<Option<Vec<[f64; 2]>>, CalibrateError> {
    let want = width as usize * height as usize * 3;
    if bgr.len() != want || want == 0 {
        return Err(CalibrateError::BadImage {
            width,
            height,
            got: bgr.len(),
            want,
        });
    }
    let img = Mat::new_rows_cols_with_bytes::<Vec3b>(height as i32, width as i32, bgr)?;
    let mut gray = Mat::default();
    cvt_color_def(&img, &mut gray, COLOR_BGR2GRAY)?;
    let size = Size::new(board.cols as i32, board.rows as i32);
    let mut corners: Vector<Point2f> = Vector::new();
    let found = find_chessboard_corners(
        &gray,
        size,
        &mut corners,
        CALIB_CB_ADAPTIVE_THRESH + CALIB_CB_NORMALIZE_IMAGE,
    )?;
    if !found || corners.len() != board.cols * board.rows {
        return Ok(None);
    }
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        1e-4,
    )?;
    corner_sub_pix(
        &gray,
        &mut corners,
        Size::new(7, 7),
        Size::new(-1, -1),
        criteria,
    )?;
    Ok(Some(
        corners.iter().map(|p| [p.x as f64, p.y as f64]).collect(),
    ))
}

/// The board's inner corners in one image (`None`: not wholly in view), and
/// the image's width and height.
pub type CornersIn = (Option<Vec<[f64; 2]>>, u32, u32);

/// [`find_corners`] on a JPEG image (a camera's `<ns>/camera/<cam>/image`).
pub fn find_corners_jpeg(board: &Board, jpeg: &[u8]) -> Result<CornersIn, CalibrateError> {
    let data = Mat::from_slice(jpeg)?;
    let img = opencv::imgcodecs::imdecode(&data, opencv::imgcodecs::IMREAD_COLOR)?;
    let (width, height) = (img.cols().max(0) as u32, img.rows().max(0) as u32);
    if width == 0 || height == 0 {
        return Err(CalibrateError::OpenCv("the image is not a JPEG".into()));
    }
    let bytes = opencv::prelude::MatTraitConstManual::data_bytes(&img)?;
    Ok((find_corners(board, bytes, width, height)?, width, height))
}

/// The mean of several detections of the same still board (frames differ
/// only by sensor noise), corner by corner.
pub fn average_corners(views: &[Vec<[f64; 2]>]) -> Option<Vec<[f64; 2]>> {
    let n = views.first()?.len();
    if views.iter().any(|v| v.len() != n) {
        return None;
    }
    Some(
        (0..n)
            .map(|i| {
                let s = views
                    .iter()
                    .fold([0.0, 0.0], |a, v| [a[0] + v[i][0], a[1] + v[i][1]]);
                [s[0] / views.len() as f64, s[1] / views.len() as f64]
            })
            .collect(),
    )
}

fn image_vector(px: &[[f64; 2]]) -> Vector<Point2f> {
    px.iter()
        .map(|p| Point2f::new(p[0] as f32, p[1] as f32))
        .collect()
}

/// Intrinsics of camera `name` from board views (corners per view), with
/// OpenCV's 5-coefficient model. Refused when there are too few views, the
/// RMS error is over [`MAX_RMS_PX`], or the numbers are implausible.
pub fn calibrate_intrinsics(
    name: &str,
    board: &Board,
    views: &[Vec<[f64; 2]>],
    width: u32,
    height: u32,
) -> Result<CameraCalibration, CalibrateError> {
    if views.len() < MIN_VIEWS {
        return Err(CalibrateError::TooFewViews {
            got: views.len(),
            need: MIN_VIEWS,
        });
    }
    let obj: Vector<Vector<Point3f>> = views.iter().map(|_| board.object_vector()).collect();
    let img: Vector<Vector<Point2f>> = views.iter().map(|v| image_vector(v)).collect();
    let mut k = Mat::default();
    let mut d = Mat::default();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let criteria = TermCriteria::new(
        TermCriteria_Type::COUNT as i32 + TermCriteria_Type::EPS as i32,
        100,
        1e-12,
    )?;
    let rms = calibrate_camera(
        &obj,
        &img,
        Size::new(width as i32, height as i32),
        &mut k,
        &mut d,
        &mut rvecs,
        &mut tvecs,
        0,
        criteria,
    )?;
    let camera_matrix = mat3(&k)?;
    let distortion = flat(&d)?;
    let (fx, fy) = (camera_matrix[0][0], camera_matrix[1][1]);
    let (cx, cy) = (camera_matrix[0][2], camera_matrix[1][2]);
    if !(rms.is_finite() && rms <= MAX_RMS_PX) {
        return Err(CalibrateError::Refused(format!(
            "RMS reprojection error {rms:.3} px is over {MAX_RMS_PX} px: blurred or mis-detected views; retake them"
        )));
    }
    let (w, h) = (width as f64, height as f64);
    if !(fx > 0.2 * w && fx < 20.0 * w && (fx / fy - 1.0).abs() < 0.05)
        || !(cx > 0.25 * w && cx < 0.75 * w && cy > 0.25 * h && cy < 0.75 * h)
    {
        return Err(CalibrateError::Refused(format!(
            "implausible intrinsics (fx {fx:.1}, fy {fy:.1}, cx {cx:.1}, cy {cy:.1} px for a {width}x{height} image): vary the board's place and tilt more"
        )));
    }
    Ok(CameraCalibration {
        name: name.to_string(),
        image_width: width,
        image_height: height,
        camera_matrix,
        distortion,
        rms_px: rms,
        views: views.len() as u32,
        date: utc_now(),
        extrinsics: None,
    })
}

/// The camera's pose in the rig frame from one view of the board (corners
/// in [`Board::object_points`] order) placed at `board_to_rig`
/// (`p_rig = R p_board + t`, mm). OpenCV may number a board's corners from
/// either end; of the two readings the one with the camera upright (the
/// image's up pointing up in the rig, as cameras are mounted) is kept.
pub fn calibrate_extrinsics(
    cam: &CameraCalibration,
    board: &Board,
    corners: &[[f64; 2]],
    board_to_rig: (Rotation3<f64>, Vector3<f64>),
) -> Result<Extrinsics, CalibrateError> {
    let mut best: Option<(f64, Extrinsics)> = None;
    for reversed in [false, true] {
        let mut px = corners.to_vec();
        if reversed {
            px.reverse();
        }
        let (r_cb, t_cb, rms) = pnp(cam, board, &px)?;
        // rig -> camera: X_c = R_cb (R_brᵀ (X - t_br)) + t_cb
        let (r_br, t_br) = &board_to_rig;
        let r = r_cb * r_br.matrix().transpose();
        let t = t_cb - r * t_br;
        // The image's up (−y of the camera) in the rig frame.
        let up = -(r.transpose() * Vector3::y());
        let e = Extrinsics {
            rotation: std::array::from_fn(|i| std::array::from_fn(|j| r[(i, j)])),
            translation_mm: t.into(),
            rms_px: rms,
            date: utc_now(),
        };
        if best.as_ref().is_none_or(|(u, _)| up.z > *u) {
            best = Some((up.z, e));
        }
    }
    best.map(|(_, e)| e)
        .ok_or_else(|| CalibrateError::NoBoard(cam.name.clone()))
}

/// Board → camera rotation, translation (mm) and RMS reprojection error.
fn pnp(
    cam: &CameraCalibration,
    board: &Board,
    px: &[[f64; 2]],
) -> Result<(Matrix3<f64>, Vector3<f64>, f64), CalibrateError> {
    let obj = board.object_vector();
    let img = image_vector(px);
    let k = Mat::from_slice_2d(&cam.camera_matrix)?;
    let d = Mat::from_slice_2d(&[cam.distortion.as_slice()])?;
    let mut rvec = Mat::default();
    let mut tvec = Mat::default();
    if !solve_pnp(
        &obj,
        &img,
        &k,
        &d,
        &mut rvec,
        &mut tvec,
        false,
        SOLVEPNP_ITERATIVE,
    )? {
        return Err(CalibrateError::NoBoard(cam.name.clone()));
    }
    let mut proj: Vector<Point2f> = Vector::new();
    project_points_def(&obj, &rvec, &tvec, &k, &d, &mut proj)?;
    let sq: f64 = proj
        .iter()
        .zip(px)
        .map(|(p, q)| (p.x as f64 - q[0]).powi(2) + (p.y as f64 - q[1]).powi(2))
        .sum();
    let rms = (sq / px.len() as f64).sqrt();
    let mut rmat = Mat::default();
    rodrigues(&rvec, &mut rmat, &mut no_array())?;
    let r = mat3(&rmat)?;
    let t = flat(&tvec)?;
    Ok((
        Matrix3::from_fn(|i, j| r[i][j]),
        Vector3::new(t[0], t[1], t[2]),
        rms,
    ))
}

fn as_f64(m: &Mat) -> Result<Mat, CalibrateError> {
    let mut d = Mat::default();
    m.convert_to(&mut d, CV_64F, 1.0, 0.0)?;
    Ok(d)
}

fn mat3(m: &Mat) -> Result<[[f64; 3]; 3], CalibrateError> {
    let d = as_f64(m)?;
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = *d.at_2d::<f64>(i as i32, j as i32)?;
        }
    }
    Ok(out)
}

fn flat(m: &Mat) -> Result<Vec<f64>, CalibrateError> {
    let d = as_f64(m)?;
    let mut out = Vec::with_capacity(d.total());
    for i in 0..d.rows() {
        for j in 0..d.cols() {
            out.push(*d.at_2d::<f64>(i, j)?);
        }
    }
    Ok(out)
}
