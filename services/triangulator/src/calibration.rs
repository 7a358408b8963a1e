//! The calibration estimates `paulctl calibrate` asks for, so that it links
//! no OpenCV (the triangulator does): `<ns>/triangulator/board` finds the
//! board in a camera's next image, `<ns>/triangulator/intrinsics` fits a
//! lens to board views, `<ns>/triangulator/extrinsics` places a calibrated
//! camera in the rig frame from still views of the board on the calibration
//! mark. Each answer runs on its own task (OpenCV on a blocking thread),
//! beside the pose loop; a bad request is answered with the field it got
//! wrong.

use std::future::Future;
use std::time::Duration;

use nalgebra::Vector3;
use paul_common::calibration::{CameraCalibration, Extrinsics};
use paul_common::geometry::quat_from_wxyz;
use paul_common::msg::{
    BoardView, BoardViewRequest, CameraImageMeta, ErrorKind, ErrorReply, ExtrinsicsRequest,
    IntrinsicsRequest,
};
use paul_common::query::{parse_request, reply};
use paul_common::Keys;
use paul_vision::calibrate::{self, Board, CalibrateError};
use serde::de::DeserializeOwned;
use serde::Serialize;
use tokio::task::JoinSet;
use zenoh::query::Query;

/// Longest wait for a camera's image.
pub const IMAGE_TIMEOUT: Duration = Duration::from_secs(10);

/// Answers the three calibration keys until the session closes (the caller
/// aborts it on shutdown).
pub async fn serve(
    session: zenoh::Session,
    keys: Keys,
    cameras: Vec<String>,
) -> Result<(), zenoh::Error> {
    let boards = session.declare_queryable(keys.triangulator_board()).await?;
    let lenses = session
        .declare_queryable(keys.triangulator_intrinsics())
        .await?;
    let poses = session
        .declare_queryable(keys.triangulator_extrinsics())
        .await?;
    let mut tasks = JoinSet::new();
    loop {
        tokio::select! {
            q = boards.recv_async() => {
                let Ok(q) = q else { break };
                let (session, keys, cameras) = (session.clone(), keys.clone(), cameras.clone());
                answer(&mut tasks, q, move |req: BoardViewRequest| async move {
                    board_view(&session, &keys, &cameras, req).await
                });
            }
            q = lenses.recv_async() => {
                let Ok(q) = q else { break };
                answer(&mut tasks, q, |req: IntrinsicsRequest| blocking(move || intrinsics(&req)));
            }
            q = poses.recv_async() => {
                let Ok(q) = q else { break };
                answer(&mut tasks, q, |req: ExtrinsicsRequest| blocking(move || extrinsics(&req)));
            }
            Some(_) = tasks.join_next(), if !tasks.is_empty() => {}
        }
    }
    Ok(())
}

/// Answers `q` on a task of its own: its request parsed (or refused with
/// the field it got wrong), then `handle`'s result.
fn answer<Req, Rep, Fut>(
    tasks: &mut JoinSet<()>,
    q: Query,
    handle: impl FnOnce(Req) -> Fut + Send + 'static,
) where
    Req: DeserializeOwned + Send,
    Rep: Serialize + Send,
    Fut: Future<Output = Result<Rep, ErrorReply>> + Send,
{
    tasks.spawn(async move {
        let result = match parse_request::<Req>(&q) {
            Ok(req) => handle(req).await,
            Err(e) => Err(e),
        };
        reply(&q, result).await;
    });
}

async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, ErrorReply> + Send + 'static,
) -> Result<T, ErrorReply> {
    tokio::task::spawn_blocking(f)
        .await
        .unwrap_or_else(|e| Err(internal(format!("calibration task: {e}"))))
}

fn internal(detail: String) -> ErrorReply {
    ErrorReply::new(ErrorKind::Internal, detail)
}

/// The board in the first image of the camera stamped at or after the
/// request's `after_ns`.
async fn board_view(
    session: &zenoh::Session,
    keys: &Keys,
    cameras: &[String],
    req: BoardViewRequest,
) -> Result<BoardView, ErrorReply> {
    if !cameras.contains(&req.camera) {
        return Err(ErrorReply::new(
            ErrorKind::NotFound,
            format!(
                "field `camera`: the rig file has no camera {:?} ({})",
                req.camera,
                cameras.join(", ")
            ),
        ));
    }
    let images = session
        .declare_subscriber(keys.camera_image(&req.camera))
        .await
        .map_err(|e| internal(format!("cannot subscribe to the images: {e}")))?;
    let deadline = tokio::time::Instant::now() + IMAGE_TIMEOUT;
    loop {
        let sample = tokio::time::timeout_at(deadline, images.recv_async())
            .await
            .map_err(|_| {
                ErrorReply::new(
                    ErrorKind::Unavailable,
                    format!(
                        "no image from camera {} within {IMAGE_TIMEOUT:?}: is paul-camera running, with `image_fps` above 0?",
                        req.camera
                    ),
                )
            })?
            .map_err(|e| internal(format!("image subscriber closed: {e}")))?;
        let meta: Option<CameraImageMeta> = sample
            .attachment()
            .and_then(|a| serde_json::from_slice(&a.to_bytes()).ok());
        let Some(meta) = meta.filter(|m| m.stamp_ns >= req.after_ns) else {
            continue;
        };
        let jpeg = sample.payload().to_bytes().into_owned();
        let (corners, width, height) = blocking(move || {
            calibrate::find_corners_jpeg(&Board::default(), &jpeg).map_err(refusal)
        })
        .await?;
        return Ok(BoardView {
            camera: req.camera,
            stamp_ns: meta.stamp_ns,
            image_width: width,
            image_height: height,
            corners_px: corners,
        });
    }
}

/// Every view must hold the whole board's corners.
fn check_views(views: &[Vec<[f64; 2]>]) -> Result<(), ErrorReply> {
    let n = Board::default().object_points().len();
    if views.is_empty() {
        return Err(ErrorReply::bad_request(
            "field `views`: no view of the board",
        ));
    }
    match views.iter().position(|v| v.len() != n) {
        Some(i) => Err(ErrorReply::bad_request(format!(
            "field `views[{i}]`: {} corners, the board has {n} inner corners",
            views[i].len()
        ))),
        None => Ok(()),
    }
}

/// The lens of the request's camera.
pub fn intrinsics(req: &IntrinsicsRequest) -> Result<CameraCalibration, ErrorReply> {
    check_views(&req.views)?;
    calibrate::calibrate_intrinsics(
        &req.camera,
        &Board::default(),
        &req.views,
        req.image_width,
        req.image_height,
    )
    .map_err(refusal)
}

/// The request's camera placed in the rig frame.
pub fn extrinsics(req: &ExtrinsicsRequest) -> Result<Extrinsics, ErrorReply> {
    check_views(&req.views)?;
    let corners = calibrate::average_corners(&req.views)
        .ok_or_else(|| ErrorReply::bad_request("field `views`: views of unequal length"))?;
    let r = quat_from_wxyz(req.board.quaternion_wxyz).to_rotation_matrix();
    let t = Vector3::from(req.board.translation_mm);
    calibrate::calibrate_extrinsics(&req.camera, &Board::default(), &corners, (r, t))
        .map_err(refusal)
}

/// A refused or failed estimate, as the error body.
fn refusal(e: CalibrateError) -> ErrorReply {
    let kind = match e {
        CalibrateError::OpenCv(_) => ErrorKind::Internal,
        CalibrateError::BadImage { .. } => ErrorKind::BadRequest,
        CalibrateError::TooFewViews { .. }
        | CalibrateError::Refused(_)
        | CalibrateError::NoBoard(_) => ErrorKind::Refused,
    };
    ErrorReply::new(kind, e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::msg::BoardTruth;

    fn lens() -> CameraCalibration {
        CameraCalibration {
            name: "cam0".into(),
            image_width: 1920,
            image_height: 1080,
            camera_matrix: [[1400.0, 0.0, 960.0], [0.0, 1400.0, 540.0], [0.0, 0.0, 1.0]],
            distortion: vec![0.0; 5],
            rms_px: 0.1,
            views: 10,
            date: String::new(),
            extrinsics: None,
        }
    }

    #[test]
    fn too_few_views_are_refused_saying_how_many_are_needed() {
        let n = Board::default().object_points().len();
        let req = IntrinsicsRequest {
            camera: "cam0".into(),
            image_width: 1920,
            image_height: 1080,
            views: vec![vec![[1.0, 2.0]; n]; 3],
        };
        let e = intrinsics(&req).unwrap_err();
        assert_eq!(e.error, ErrorKind::Refused, "{e:?}");
        assert!(e.detail.contains("at least 8"), "{}", e.detail);
    }

    #[test]
    fn a_view_short_of_corners_is_named() {
        let n = Board::default().object_points().len();
        let req = ExtrinsicsRequest {
            camera: lens(),
            views: vec![vec![[1.0, 2.0]; n], vec![[1.0, 2.0]; n - 1]],
            board: BoardTruth {
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                translation_mm: [0.0; 3],
            },
        };
        let e = extrinsics(&req).unwrap_err();
        assert_eq!(e.error, ErrorKind::BadRequest);
        assert!(e.detail.contains("field `views[1]`"), "{}", e.detail);
        let none = ExtrinsicsRequest {
            views: Vec::new(),
            ..req
        };
        assert!(extrinsics(&none)
            .unwrap_err()
            .detail
            .contains("field `views`"));
    }
}
