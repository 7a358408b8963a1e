//! The `paul-camera` process for one camera: a capture thread (the source,
//! reopened with back-off when it fails), a detector thread (newest frame
//! only, too-old frames dropped), `<ns>/camera/<cam>/blobs` every frame,
//! JPEG frames on `<ns>/camera/<cam>/image` at `image_fps`, and the
//! `<ns>/camera/<cam>/info` queryable.

mod capture;
mod process;
mod slot;
mod stats;

pub use process::{encode_jpeg, too_old, Processor};
pub use slot::Slot;
pub use stats::{Snapshot, Stats};

use std::future::Future;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use zenoh::bytes::Encoding;

use paul_common::config::{CameraSection, CameraSource, LoadedConfig};
use paul_common::msg::{CameraInfo, SimTruth};
use paul_common::query::reply;
use paul_common::Keys;
use paul_twin::render::{CameraRenderer, RenderParams};

use crate::rig::{calibration_in_use, camera_section, virtual_camera};
use crate::source::{FolderSource, Opener, SimSource, Source, TruthSlot, VideoSource};
use paul_vision::detect::{Detector, DetectorParams};

/// Why the camera service could not run.
#[derive(Debug, thiserror::Error)]
pub enum CameraError {
    #[error("{0}")]
    Config(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("cannot start a thread: {0}")]
    Thread(std::io::Error),
}

/// Runs camera `cam` of the rig until `shutdown` resolves.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    cam: String,
    shutdown: impl Future<Output = ()>,
) -> Result<(), CameraError> {
    let section = camera_section(&config, &cam)
        .map_err(CameraError::Config)?
        .clone();
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let zerr = |e: zenoh::Error| CameraError::Zenoh(e.to_string());
    // One core per camera process: OpenCV's own thread pool would fight the
    // other cameras and services for the same cores.
    let _ = opencv::core::set_num_threads(1);

    let mut subscriber = None;
    let open: Opener = match section.source {
        CameraSource::Sim => {
            let (index, camera) = virtual_camera(&config, &cam).ok_or_else(|| {
                CameraError::Config(format!(
                    "camera {cam}: the simulated rig has virtual cameras cam0 and cam1 only"
                ))
            })?;
            let params = config.rig.sim.clone().unwrap_or_default();
            let seed = params.seed.wrapping_mul(16).wrapping_add(index as u64);
            let renderer = CameraRenderer::new(camera, RenderParams::with_seed(seed))
                .map_err(|e| CameraError::Config(format!("camera {cam}: {e}")))?;
            let renderer = Arc::new(renderer);
            let truth = Arc::new(TruthSlot::default());
            let slot = truth.clone();
            subscriber = Some(
                session
                    .declare_subscriber(keys.sim_truth())
                    .callback(move |sample| {
                        if let Ok(t) =
                            serde_json::from_slice::<SimTruth>(&sample.payload().to_bytes())
                        {
                            slot.put(t);
                        }
                    })
                    .await
                    .map_err(zerr)?,
            );
            let (cam, fps) = (cam.clone(), section.fps);
            Box::new(move || {
                let s: Box<dyn Source> = Box::new(SimSource::new(
                    &cam,
                    renderer.clone(),
                    &params,
                    truth.clone(),
                    fps,
                ));
                Ok(s)
            })
        }
        CameraSource::V4l2 | CameraSource::File => {
            let device = section
                .device
                .as_ref()
                .map(|d| config.resolve(d))
                .ok_or_else(|| {
                    CameraError::Config(format!(
                        "camera {cam}: `device` is required for a {} camera",
                        section.source.as_str()
                    ))
                })?;
            let s = section.clone();
            Box::new(move || {
                let src: Box<dyn Source> = match s.source {
                    CameraSource::V4l2 => {
                        Box::new(VideoSource::v4l2(&device, s.width, s.height, s.fps)?)
                    }
                    _ if device.is_dir() => Box::new(FolderSource::open(&device, s.fps)?),
                    _ => Box::new(VideoSource::file(&device, s.fps)?),
                };
                Ok(src)
            })
        }
    };

    let blobs = session
        .declare_publisher(keys.camera_blobs(&cam))
        .encoding(Encoding::APPLICATION_JSON)
        .express(true)
        .await
        .map_err(zerr)?;
    let image = session
        .declare_publisher(keys.camera_image(&cam))
        .encoding(Encoding::IMAGE_JPEG)
        .await
        .map_err(zerr)?;
    let queryable = session
        .declare_queryable(keys.camera_info(&cam))
        .await
        .map_err(zerr)?;

    let slot = Arc::new(Slot::default());
    let stats = Arc::new(Stats::default());
    let stop = Arc::new(AtomicBool::new(false));
    let period = Duration::from_secs_f64(1.0 / section.fps);
    let processor = Processor {
        cam: cam.clone(),
        detector: Detector::new(DetectorParams::default()),
        period,
        image_period: (section.image_fps > 0.0)
            .then(|| Duration::from_secs_f64(1.0 / section.image_fps)),
        blobs,
        image,
        slot: slot.clone(),
        stats: stats.clone(),
        stop: stop.clone(),
    };
    let capture = {
        let (slot, stats, stop) = (slot.clone(), stats.clone(), stop.clone());
        std::thread::Builder::new()
            .name(format!("capture-{cam}"))
            .spawn(move || capture::capture_loop(open, slot, stats, stop))
            .map_err(CameraError::Thread)?
    };
    let detector = std::thread::Builder::new()
        .name(format!("detect-{cam}"))
        .spawn(move || processor.run())
        .map_err(CameraError::Thread)?;
    tracing::info!(
        "camera {cam}: {} source at {} fps, images at {} fps",
        section.source.as_str(),
        section.fps,
        section.image_fps
    );

    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            _ = &mut shutdown => break,
            q = queryable.recv_async() => {
                let Ok(q) = q else { break };
                let info = camera_info(&config, &section, &stats.snapshot());
                reply(&q, Ok(info)).await;
            }
        }
    }
    stop.store(true, Ordering::Relaxed);
    slot.wake();
    drop(subscriber);
    let _ = tokio::task::spawn_blocking(move || {
        let _ = capture.join();
        let _ = detector.join();
    })
    .await;
    Ok(())
}

/// The `info` reply from the counters.
pub fn camera_info(config: &LoadedConfig, section: &CameraSection, s: &Snapshot) -> CameraInfo {
    CameraInfo {
        cam: section.name.clone(),
        source: section.source,
        device: section
            .device
            .as_ref()
            .filter(|_| section.source != CameraSource::Sim)
            .map(|d| config.resolve(d).display().to_string()),
        state: s.state,
        last_error: s.last_error.clone(),
        reopens: s.reopens,
        width: s.size.0,
        height: s.size.1,
        fps_target: section.fps,
        fps: s.fps,
        frames: s.frames,
        dropped: s.dropped,
        detect_ms: s.detect_ms,
        tracking_frames: s.tracking_frames,
        full_frames: s.full_frames,
        candidates: s.candidates,
        images: s.images,
        image_fps: s.image_fps,
        calibration: calibration_in_use(config, &section.name),
    }
}
