//! The beacon detector of DESIGN §7, run on every frame: per colour an HSV
//! threshold (red wraps at hue 0/180), `connectedComponentsWithStats`, the
//! most circular component of plausible size, and its intensity-weighted
//! sub-pixel centroid. A colour found in the last frame is searched only in
//! a region of interest around it (tracking); a lost one in the full frame.
//!
//! Plain and synchronous: one [`Detector`] per camera, fed one BGR8 frame at
//! a time (a `CV_8UC3` `Mat`, or a `paul_sim::render::Frame` through
//! [`Detector::detect_bgr`]).

mod colour;
mod search;

#[cfg(test)]
mod tests;

pub use colour::{default_bands, HsvBand};

use opencv::core::{Mat, Rect, Size, ToInputArray, Vec3b};
use opencv::imgproc;
use opencv::prelude::*;

use paul_common::msg::Blob;
use paul_common::msg::Sphere;

use search::Scratch;

/// Why a frame could not be searched.
#[derive(Debug, thiserror::Error)]
pub enum DetectError {
    #[error("frame is not 8-bit BGR (CV_8UC3): type {0}")]
    BadType(i32),
    #[error("frame of {width}x{height} with {bytes} bytes: expected width*height*3")]
    BadSize {
        width: u32,
        height: u32,
        bytes: usize,
    },
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// The detector's tuning. [`DetectorParams::default`] suits the rig's
/// 1080p cameras at 0.8–1.3 m from 20 mm spheres.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorParams {
    /// HSV bands, indexed like [`Sphere::ALL`].
    pub bands: [HsvBand; 3],
    /// Smallest component that can be a sphere, pixels.
    pub min_area_px: i32,
    /// Largest component that can be a sphere, pixels.
    pub max_area_px: i32,
    /// Lowest circularity (0–1) a sphere may have.
    pub min_score: f64,
    /// Region of interest around a tracked sphere: half its side is
    /// `roi_margin_px + roi_radius_factor * radius`.
    pub roi_margin_px: i32,
    pub roi_radius_factor: f64,
    /// Where the centroid's brightness weights start, as a fraction of the
    /// way from the band's `val_min` to the component's peak (0–1).
    pub weight_floor: f64,
    /// Track spheres from frame to frame; `false` searches every frame whole.
    pub tracking: bool,
}

impl Default for DetectorParams {
    fn default() -> Self {
        DetectorParams {
            bands: default_bands(),
            min_area_px: 12,
            max_area_px: 40_000,
            min_score: 0.45,
            roi_margin_px: 48,
            roi_radius_factor: 4.0,
            weight_floor: 0.7,
            tracking: true,
        }
    }
}

/// How a colour was searched in a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Only the region around its last position.
    Tracking,
    /// The whole frame (lost, or tracking failed).
    Full,
}

/// One found sphere, in full-frame pixel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    pub colour: Sphere,
    /// Intensity-weighted centroid, pixels (pixel centres at integers).
    pub u: f64,
    pub v: f64,
    /// Radius of the disc of the same area, pixels.
    pub radius_px: f64,
    /// Circularity, 0–1 (1: a filled disc).
    pub score: f64,
    /// Pixels in the component.
    pub area_px: i32,
}

impl Detection {
    /// As a `<ns>/camera/<cam>/blobs` entry.
    pub fn blob(&self) -> Blob {
        Blob {
            color: self.colour.key().to_string(),
            u: self.u,
            v: self.v,
            radius_px: self.radius_px,
            score: self.score,
        }
    }
}

/// What the detector did for one colour in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ColourResult {
    pub colour: Sphere,
    /// The sphere, when one candidate was circular enough.
    pub detection: Option<Detection>,
    /// Components of plausible size seen in the search that decided (0: none,
    /// more than 1: a reflection or clutter beside the sphere).
    pub candidates: u32,
    /// Where it looked last.
    pub mode: Mode,
}

/// The detector's result for one frame, indexed like [`Sphere::ALL`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameResult {
    pub colours: [ColourResult; 3],
}

impl FrameResult {
    /// The found spheres as blobs, green, red, blue.
    pub fn blobs(&self) -> Vec<Blob> {
        self.detections().map(|d| d.blob()).collect()
    }

    /// The found spheres.
    pub fn detections(&self) -> impl Iterator<Item = &Detection> {
        self.colours.iter().filter_map(|c| c.detection.as_ref())
    }

    /// The result of `colour`.
    pub fn of(&self, colour: Sphere) -> &ColourResult {
        &self.colours[index(colour)]
    }

    /// `Full` when any colour needed the full frame.
    pub fn mode(&self) -> Mode {
        if self.colours.iter().any(|c| c.mode == Mode::Full) {
            Mode::Full
        } else {
            Mode::Tracking
        }
    }
}

fn index(colour: Sphere) -> usize {
    match colour {
        Sphere::Green => 0,
        Sphere::Red => 1,
        Sphere::Blue => 2,
    }
}

/// A sphere's last position, for the next frame's region of interest.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Track {
    u: f64,
    v: f64,
    radius_px: f64,
}

/// One camera's detector: parameters, the spheres it tracks and the
/// buffers it reuses between frames.
pub struct Detector {
    params: DetectorParams,
    tracks: [Option<Track>; 3],
    size: Size,
    full_hsv: Mat,
    roi_hsv: Mat,
    scratch: Scratch,
}

impl Detector {
    pub fn new(params: DetectorParams) -> Detector {
        Detector {
            params,
            tracks: [None; 3],
            size: Size::default(),
            full_hsv: Mat::default(),
            roi_hsv: Mat::default(),
            scratch: Scratch::default(),
        }
    }

    pub fn params(&self) -> &DetectorParams {
        &self.params
    }

    /// Forgets every tracked sphere: the next frame is searched whole.
    pub fn reset(&mut self) {
        self.tracks = [None; 3];
    }

    /// Searches one BGR8 frame given as bytes (`width * height * 3`, rows
    /// without padding), such as a `paul_sim::render::Frame`.
    pub fn detect_bgr(
        &mut self,
        data: &[u8],
        width: u32,
        height: u32,
    ) -> Result<FrameResult, DetectError> {
        if data.len() != width as usize * height as usize * 3 || width == 0 || height == 0 {
            return Err(DetectError::BadSize {
                width,
                height,
                bytes: data.len(),
            });
        }
        let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(height as i32, width as i32, data)?;
        self.detect(&mat)
    }

    /// Searches one frame (`CV_8UC3`, B G R).
    pub fn detect(
        &mut self,
        frame: &(impl MatTraitConst + ToInputArray),
    ) -> Result<FrameResult, DetectError> {
        if frame.typ() != opencv::core::CV_8UC3 {
            return Err(DetectError::BadType(frame.typ()));
        }
        let size = frame.size()?;
        if size != self.size {
            self.size = size;
            self.reset();
        }
        let full = Rect::new(0, 0, size.width, size.height);
        let rois: [Option<Rect>; 3] = std::array::from_fn(|i| {
            self.tracks[i]
                .filter(|_| self.params.tracking)
                .map(|t| self.roi(t, full))
        });
        // One conversion for the tracked colours' regions when they overlap
        // (the spheres are close together), else one per region.
        let tracked: Vec<Rect> = rois.iter().flatten().copied().collect();
        let union = tracked.iter().copied().reduce(|a, b| a | b);
        let shared = union
            .filter(|u| (u.area() as i64) <= tracked.iter().map(|r| r.area() as i64).sum::<i64>());
        if let Some(u) = shared {
            let view = Mat::roi(frame, u)?;
            imgproc::cvt_color_def(&view, &mut self.roi_hsv, imgproc::COLOR_BGR2HSV)?;
        }
        let mut full_done = false;
        let mut out = Sphere::ALL.map(|colour| ColourResult {
            colour,
            detection: None,
            candidates: 0,
            mode: Mode::Full,
        });
        for (i, colour) in Sphere::ALL.into_iter().enumerate() {
            let band = self.params.bands[i];
            let mut found = None;
            if let Some(roi) = rois[i] {
                let s = match shared {
                    Some(u) => {
                        let local = Rect::new(roi.x - u.x, roi.y - u.y, roi.width, roi.height);
                        let view = Mat::roi(&self.roi_hsv, local)?;
                        search::search(&view, roi, full, band, &self.params, &mut self.scratch)?
                    }
                    None => {
                        let view = Mat::roi(frame, roi)?;
                        imgproc::cvt_color_def(&view, &mut self.roi_hsv, imgproc::COLOR_BGR2HSV)?;
                        search::search(
                            &self.roi_hsv,
                            roi,
                            full,
                            band,
                            &self.params,
                            &mut self.scratch,
                        )?
                    }
                };
                out[i].candidates = s.candidates;
                if let Some(d) = s.best.filter(|_| !s.cut) {
                    out[i].mode = Mode::Tracking;
                    found = Some(d);
                }
            }
            if found.is_none() {
                if !full_done {
                    imgproc::cvt_color_def(frame, &mut self.full_hsv, imgproc::COLOR_BGR2HSV)?;
                    full_done = true;
                }
                let s = search::search(
                    &self.full_hsv,
                    full,
                    full,
                    band,
                    &self.params,
                    &mut self.scratch,
                )?;
                out[i].candidates = s.candidates;
                out[i].mode = Mode::Full;
                found = s.best;
            }
            out[i].detection = found.map(|b| Detection {
                colour,
                u: b.u,
                v: b.v,
                radius_px: b.radius_px,
                score: b.score,
                area_px: b.area_px,
            });
            self.tracks[i] = found.map(|b| Track {
                u: b.u,
                v: b.v,
                radius_px: b.radius_px,
            });
        }
        Ok(FrameResult { colours: out })
    }

    /// The region of interest around `t`, inside `full`.
    fn roi(&self, t: Track, full: Rect) -> Rect {
        let half = (f64::from(self.params.roi_margin_px)
            + self.params.roi_radius_factor * t.radius_px)
            .min(f64::from(full.width.max(full.height)))
            .ceil() as i32;
        let (cx, cy) = (t.u.round() as i32, t.v.round() as i32);
        let x0 = (cx - half).clamp(0, full.width - 1);
        let y0 = (cy - half).clamp(0, full.height - 1);
        let x1 = (cx + half + 1).clamp(x0 + 1, full.width);
        let y1 = (cy + half + 1).clamp(y0 + 1, full.height);
        Rect::new(x0, y0, x1 - x0, y1 - y0)
    }
}
