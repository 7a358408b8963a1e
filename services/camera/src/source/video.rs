//! OpenCV `VideoCapture` sources (a V4L2 camera at 1920×1080, 60 fps, MJPG;
//! or a video file played at the configured rate) and a folder of images.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use opencv::core::Mat;
use opencv::prelude::*;
use opencv::{imgcodecs, videoio};

use super::{sleep_unless, Captured, Image, Source, SourceError};
use paul_common::now_ns;

/// A V4L2 device or a video file.
pub struct VideoSource {
    what: String,
    cap: videoio::VideoCapture,
    /// Pace for a file (a camera paces itself).
    pace: Option<Pacer>,
    seq: u64,
}

impl VideoSource {
    /// Opens a V4L2 camera and asks for MJPG at `width`×`height`, `fps`.
    pub fn v4l2(device: &Path, width: u32, height: u32, fps: f64) -> Result<Self, SourceError> {
        let what = format!("camera {}", device.display());
        let err = |why: String| SourceError::Open {
            what: what.clone(),
            why,
        };
        if !device.exists() {
            return Err(err("no such device".into()));
        }
        let path = device.to_string_lossy();
        let mut cap = videoio::VideoCapture::from_file(&path, videoio::CAP_V4L2)
            .map_err(|e| err(e.to_string()))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(err("OpenCV's V4L2 backend cannot open it".into()));
        }
        let mjpg =
            videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').map_err(|e| err(e.to_string()))?;
        for (prop, value) in [
            (videoio::CAP_PROP_FOURCC, f64::from(mjpg)),
            (videoio::CAP_PROP_FRAME_WIDTH, f64::from(width)),
            (videoio::CAP_PROP_FRAME_HEIGHT, f64::from(height)),
            (videoio::CAP_PROP_FPS, fps),
            // One buffered frame: never read an old one.
            (videoio::CAP_PROP_BUFFERSIZE, 1.0),
        ] {
            let _ = cap.set(prop, value);
        }
        let got = (
            cap.get(videoio::CAP_PROP_FRAME_WIDTH).unwrap_or(0.0),
            cap.get(videoio::CAP_PROP_FRAME_HEIGHT).unwrap_or(0.0),
            cap.get(videoio::CAP_PROP_FPS).unwrap_or(0.0),
        );
        tracing::info!(
            "{what} open: {}x{} at {} fps (asked {width}x{height} at {fps})",
            got.0,
            got.1,
            got.2
        );
        Ok(VideoSource {
            what,
            cap,
            pace: None,
            seq: 0,
        })
    }

    /// Opens a video file, played at `fps`.
    pub fn file(file: &Path, fps: f64) -> Result<Self, SourceError> {
        let what = format!("video {}", file.display());
        let err = |why: String| SourceError::Open {
            what: what.clone(),
            why,
        };
        if !file.is_file() {
            return Err(err("no such file".into()));
        }
        let cap = videoio::VideoCapture::from_file(&file.to_string_lossy(), videoio::CAP_ANY)
            .map_err(|e| err(e.to_string()))?;
        if !cap.is_opened().unwrap_or(false) {
            return Err(err("OpenCV cannot decode it".into()));
        }
        Ok(VideoSource {
            what,
            cap,
            pace: Some(Pacer::new(fps)),
            seq: 0,
        })
    }
}

impl Source for VideoSource {
    fn next(
        &mut self,
        stop: &AtomicBool,
        recycled: Option<Image>,
    ) -> Result<Option<Captured>, SourceError> {
        if let Some(p) = &mut self.pace {
            p.wait(stop);
        }
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(None);
        }
        let mut mat = match recycled {
            Some(Image::Mat(m)) => m,
            _ => Mat::default(),
        };
        let lost = |why: String| SourceError::Lost {
            what: self.what.clone(),
            why,
        };
        let ok = self.cap.read(&mut mat).map_err(|e| lost(e.to_string()))?;
        if !ok || mat.empty() {
            let why = if self.pace.is_some() {
                "end of the file (it plays again)"
            } else {
                "no frame (unplugged?)"
            };
            return Err(lost(why.into()));
        }
        let stamp_ns = now_ns();
        self.seq += 1;
        Ok(Some(Captured {
            seq: self.seq,
            stamp_ns,
            fresh: false,
            image: Image::Mat(mat),
        }))
    }
}

/// A folder of images (png, jpg, bmp, tif), in name order, at `fps`.
pub struct FolderSource {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    pace: Pacer,
    seq: u64,
}

impl FolderSource {
    pub fn open(dir: &Path, fps: f64) -> Result<Self, SourceError> {
        let err = |why: String| SourceError::Open {
            what: format!("image folder {}", dir.display()),
            why,
        };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| err(e.to_string()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension()
                    .and_then(|e| e.to_str())
                    .map(|e| e.to_ascii_lowercase())
                    .is_some_and(|e| {
                        matches!(e.as_str(), "png" | "jpg" | "jpeg" | "bmp" | "tif" | "tiff")
                    })
            })
            .collect();
        if files.is_empty() {
            return Err(err("no images (png, jpg, bmp, tif) in it".into()));
        }
        files.sort();
        Ok(FolderSource {
            dir: dir.to_path_buf(),
            files,
            next: 0,
            pace: Pacer::new(fps),
            seq: 0,
        })
    }
}

impl Source for FolderSource {
    fn next(
        &mut self,
        stop: &AtomicBool,
        _recycled: Option<Image>,
    ) -> Result<Option<Captured>, SourceError> {
        self.pace.wait(stop);
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return Ok(None);
        }
        let Some(file) = self.files.get(self.next) else {
            return Err(SourceError::Lost {
                what: format!("image folder {}", self.dir.display()),
                why: "last image shown (it plays again)".into(),
            });
        };
        self.next += 1;
        let mat =
            imgcodecs::imread(&file.to_string_lossy(), imgcodecs::IMREAD_COLOR).map_err(|e| {
                SourceError::Lost {
                    what: format!("image {}", file.display()),
                    why: e.to_string(),
                }
            })?;
        if mat.empty() {
            return Err(SourceError::Lost {
                what: format!("image {}", file.display()),
                why: "not a readable image".into(),
            });
        }
        self.seq += 1;
        Ok(Some(Captured {
            seq: self.seq,
            stamp_ns: now_ns(),
            fresh: false,
            image: Image::Mat(mat),
        }))
    }
}

/// Paces frames at a fixed rate; a late frame moves the schedule on rather
/// than bursting to catch up.
pub struct Pacer {
    period: Duration,
    next: Option<Instant>,
}

impl Pacer {
    pub fn new(fps: f64) -> Pacer {
        Pacer {
            period: Duration::from_secs_f64(1.0 / fps.max(0.1)),
            next: None,
        }
    }

    /// Waits for the next tick.
    pub fn wait(&mut self, stop: &AtomicBool) {
        let now = Instant::now();
        let next = *self.next.get_or_insert(now);
        if next > now {
            sleep_unless(stop, next - now);
        }
        let after = next + self.period;
        self.next = Some(if after < Instant::now() {
            Instant::now() + self.period
        } else {
            after
        });
    }
}
