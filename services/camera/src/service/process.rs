//! The detector thread: takes the newest frame, drops it when it is older
//! than two frame periods, else detects, publishes the blobs, and now and
//! then a JPEG of the frame.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use opencv::core::{Mat, Vec3b, Vector};
use opencv::imgcodecs;
use opencv::prelude::*;
use zenoh::pubsub::Publisher;
use zenoh::Wait;

use paul_common::msg::{CameraBlobs, CameraImageMeta};

use paul_common::now_ns;

use super::{Slot, Stats};
use crate::source::{Captured, Image};
use paul_vision::detect::{DetectError, Detector, FrameResult};

/// Whether a frame stamped `stamp_ns` is too old at `now_ns` to be processed:
/// older than two frame periods.
pub fn too_old(stamp_ns: u64, now_ns: u64, period: Duration) -> bool {
    now_ns.saturating_sub(stamp_ns) > 2 * period.as_nanos() as u64
}

/// JPEG quality of the published images (high: calibration reads corners
/// from them).
pub const JPEG_QUALITY: i32 = 90;

/// What the detector thread needs.
pub struct Processor {
    pub cam: String,
    pub detector: Detector,
    pub period: Duration,
    /// Time between two published images (`None`: no images).
    pub image_period: Option<Duration>,
    pub blobs: Publisher<'static>,
    pub image: Publisher<'static>,
    pub slot: Arc<Slot>,
    pub stats: Arc<Stats>,
    pub stop: Arc<AtomicBool>,
}

impl Processor {
    /// Runs until `stop` is raised.
    pub fn run(mut self) {
        let mut last_image: Option<Instant> = None;
        let mut warned = false;
        while !self.stop.load(Ordering::Relaxed) {
            let Some(frame) = self.slot.take(Duration::from_millis(100)) else {
                continue;
            };
            if too_old(frame.stamp_ns, now_ns(), self.period) {
                self.stats.count_drop();
                self.slot.recycle(frame.image);
                continue;
            }
            if frame.fresh {
                self.detector.reset();
            }
            let t0 = Instant::now();
            let result = detect(&mut self.detector, &frame.image);
            let detect_ms = t0.elapsed().as_secs_f64() * 1e3;
            match result {
                Ok(result) => {
                    self.publish_blobs(&frame, &result);
                    self.stats
                        .record_frame(frame.image.size(), &result, detect_ms);
                    warned = false;
                }
                Err(e) => {
                    if !warned {
                        tracing::warn!("frame {} not searched: {e}", frame.seq);
                        warned = true;
                    }
                    self.stats.count_drop();
                }
            }
            let due = self
                .image_period
                .is_some_and(|p| last_image.is_none_or(|t| t.elapsed() >= p));
            if due {
                last_image = Some(Instant::now());
                match self.publish_image(&frame) {
                    Ok(()) => self.stats.record_image(),
                    Err(e) => tracing::warn!("cannot publish image {}: {e}", frame.seq),
                }
            }
            self.slot.recycle(frame.image);
        }
    }

    fn publish_blobs(&self, frame: &Captured, result: &FrameResult) {
        let msg = CameraBlobs {
            cam: self.cam.clone(),
            seq: frame.seq,
            stamp_ns: frame.stamp_ns,
            blobs: result.blobs(),
            parts: result.parts(),
        };
        match serde_json::to_vec(&msg) {
            Ok(body) => {
                if let Err(e) = self.blobs.put(body).wait() {
                    tracing::warn!("cannot publish blobs: {e}");
                }
            }
            Err(e) => tracing::warn!("cannot encode blobs: {e}"),
        }
    }

    fn publish_image(&self, frame: &Captured) -> Result<(), String> {
        let jpeg = encode_jpeg(&frame.image).map_err(|e| e.to_string())?;
        let (width, height) = frame.image.size();
        let meta = CameraImageMeta {
            cam: self.cam.clone(),
            seq: frame.seq,
            stamp_ns: frame.stamp_ns,
            width,
            height,
        };
        let meta = serde_json::to_vec(&meta).map_err(|e| e.to_string())?;
        self.image
            .put(jpeg.to_vec())
            .attachment(meta)
            .wait()
            .map_err(|e| e.to_string())
    }
}

fn detect(det: &mut Detector, image: &Image) -> Result<FrameResult, DetectError> {
    match image {
        Image::Bgr(f) => det.detect_bgr(&f.data, f.width, f.height),
        Image::Mat(m) => det.detect(m),
    }
}

/// The frame as JPEG bytes.
pub fn encode_jpeg(image: &Image) -> Result<Vector<u8>, DetectError> {
    let params = Vector::from_slice(&[imgcodecs::IMWRITE_JPEG_QUALITY, JPEG_QUALITY]);
    let mut out = Vector::new();
    match image {
        Image::Bgr(f) => {
            let mat =
                Mat::new_rows_cols_with_bytes::<Vec3b>(f.height as i32, f.width as i32, &f.data)?;
            imgcodecs::imencode(".jpg", &mat, &mut out, &params)?;
        }
        Image::Mat(m) => {
            imgcodecs::imencode(".jpg", m, &mut out, &params)?;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_frame_older_than_two_periods_is_too_old() {
        let p = Duration::from_millis(33);
        let now = 1_000_000_000;
        assert!(!too_old(now - 10_000_000, now, p));
        assert!(!too_old(now - 66_000_000, now, p));
        assert!(too_old(now - 67_000_000, now, p));
        assert!(
            !too_old(now + 5, now, p),
            "a stamp from the future is not old"
        );
    }

    #[test]
    fn a_rendered_frame_encodes_as_jpeg() {
        let f = paul_twin::render::Frame::new(64, 48);
        let jpeg = encode_jpeg(&Image::Bgr(f)).unwrap();
        assert_eq!(&jpeg.to_vec()[..2], &[0xff, 0xd8]);
    }
}
