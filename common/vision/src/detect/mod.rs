//! The beacon detector of DESIGN §7, run on every frame: per colour an HSV
//! threshold (red wraps at hue 0/180), `connectedComponentsWithStats`, the
//! most circular component of plausible size, and its intensity-weighted
//! sub-pixel centroid over the pixels vivid enough to be the sphere's own
//! (not its glow on a pale surface); the centre of a circle fitted to its
//! free outline when another sphere's image or the arm hides part of it;
//! none when too little of it shows. A colour found in the last frame is
//! searched only in a region of interest around it (tracking); a lost one
//! in the full frame. Either way a cheap pass over the BGR pixels first
//! picks the parts of the region where something is lit, and only those are
//! converted to HSV and searched.
//!
//! Plain and synchronous: one [`Detector`] per camera, fed one BGR8 frame at
//! a time (a `CV_8UC3` `Mat`, or a `paul_twin::render::Frame` through
//! [`Detector::detect_bgr`]).

mod bands;
mod circle;
mod colour;
mod prefilter;
mod search;

#[cfg(test)]
mod tests;

pub use colour::{default_bands, HsvBand};
pub use search::InView;

use opencv::core::{Mat, Rect, Size, ToInputArray, Vec3b};
use opencv::prelude::*;

use paul_common::msg::Sphere;
use paul_common::msg::{Blob, BlobPart};

use bands::BandMasks;
use prefilter::{Gate, Prefilter};
use search::{Scratch, Search};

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
    /// The core's least saturation, as a fraction of the way from the
    /// band's `sat_min` to the component's peak (0–1): the sphere's glow on
    /// a pale surface is as bright as its disc but paler, and is left out
    /// of the centroid and of the outline (outside the inner half of the
    /// component, where a lit disc is whiter).
    pub sat_floor: f64,
    /// Track spheres from frame to frame; `false` searches every frame whole.
    pub tracking: bool,
    /// Convert to HSV and search only the parts of a region where a pixel
    /// is bright and saturated enough for some band (the same result, much
    /// sooner); `false` converts and searches whole regions.
    pub prefilter: bool,
    /// Centre a partly hidden sphere on a circle fitted to its free
    /// outline (report it occluded when that cannot be placed), and scale a
    /// touched sphere's score by its free share; `false` keeps the
    /// brightness-weighted centroid of whatever is visible.
    pub outline_fit: bool,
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
            sat_floor: 0.5,
            tracking: true,
            prefilter: true,
            outline_fit: true,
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
    /// Partly hidden (by another sphere or the arm): centred on a circle
    /// fitted to its free outline.
    pub hidden: bool,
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
    /// The sphere, when one candidate was circular enough and its centre
    /// could be placed.
    pub detection: Option<Detection>,
    /// What showed of that candidate, placed or not.
    pub seen: Option<InView>,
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

    /// What showed of each colour, placed or not, green, red, blue.
    pub fn parts(&self) -> Vec<BlobPart> {
        self.colours
            .iter()
            .filter_map(|c| {
                c.seen.map(|s| BlobPart {
                    color: c.colour.key().to_string(),
                    u: s.u,
                    v: s.v,
                    area_px: s.area_px,
                })
            })
            .collect()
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
    /// A copy of a frame that was not continuous in memory.
    copy: Mat,
    prefilter: Prefilter,
    rects: Vec<Rect>,
    masks: BandMasks,
    scratch: Scratch,
}

impl Detector {
    pub fn new(params: DetectorParams) -> Detector {
        Detector {
            params,
            tracks: [None; 3],
            size: Size::default(),
            copy: Mat::default(),
            prefilter: Prefilter::default(),
            rects: Vec::new(),
            masks: BandMasks::default(),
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
    /// without padding), such as a `paul_twin::render::Frame`.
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
        self.detect_continuous(&mat, data)
    }

    /// Searches one frame (`CV_8UC3`, B G R).
    pub fn detect(
        &mut self,
        frame: &(impl MatTraitConst + ToInputArray),
    ) -> Result<FrameResult, DetectError> {
        if frame.typ() != opencv::core::CV_8UC3 {
            return Err(DetectError::BadType(frame.typ()));
        }
        if frame.is_continuous() {
            return self.detect_continuous(frame, frame.data_bytes()?);
        }
        // A region of a larger image: rows with gaps between them.
        let mut copy = std::mem::take(&mut self.copy);
        frame.copy_to(&mut copy)?;
        let res = self.detect_continuous(&copy, copy.data_bytes()?);
        self.copy = copy;
        res
    }

    /// [`Detector::detect`] on a `CV_8UC3` frame whose pixels are `bytes`.
    fn detect_continuous(
        &mut self,
        frame: &(impl MatTraitConst + ToInputArray),
        bytes: &[u8],
    ) -> Result<FrameResult, DetectError> {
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
        // One search of the tracked colours' regions together when they
        // overlap (the spheres are close together), else one per region.
        let tracked: Vec<(usize, Rect)> = rois
            .iter()
            .enumerate()
            .filter_map(|(i, r)| r.map(|r| (i, r)))
            .collect();
        let union = tracked.iter().map(|t| t.1).reduce(|a, b| a | b);
        let shared = union.filter(|u| {
            (u.area() as i64) <= tracked.iter().map(|t| t.1.area() as i64).sum::<i64>()
        });
        let mut searches = [None; 3];
        match shared {
            Some(u) => self.search_region(bytes, u, &tracked, &mut searches)?,
            None => {
                for t in &tracked {
                    self.search_region(bytes, t.1, &[*t], &mut searches)?;
                }
            }
        }
        let mut out = Sphere::ALL.map(|colour| ColourResult {
            colour,
            detection: None,
            seen: None,
            candidates: 0,
            mode: Mode::Full,
        });
        let mut found: [Option<search::Found>; 3] = [None; 3];
        let mut lost = Vec::new();
        for i in 0..3 {
            match searches[i] {
                Some(s) => {
                    out[i].candidates = s.candidates;
                    match s.best.filter(|_| !s.cut) {
                        Some(b) => {
                            out[i].mode = Mode::Tracking;
                            found[i] = Some(b);
                        }
                        None => lost.push((i, full)),
                    }
                }
                None => lost.push((i, full)),
            }
        }
        if !lost.is_empty() {
            let mut whole = [None; 3];
            self.search_region(bytes, full, &lost, &mut whole)?;
            for (i, _) in lost {
                let s = whole[i].unwrap_or(Search::NONE);
                out[i].candidates = s.candidates;
                out[i].mode = Mode::Full;
                found[i] = s.best;
            }
        }
        for (i, colour) in Sphere::ALL.into_iter().enumerate() {
            out[i].seen = found[i].map(|b| b.seen);
            // What shows of a sphere not placed is no detection.
            found[i] = found[i].filter(|b| b.placed);
            out[i].detection = found[i].map(|b| Detection {
                colour,
                u: b.u,
                v: b.v,
                radius_px: b.radius_px,
                score: b.score,
                area_px: b.area_px,
                hidden: b.hidden,
            });
            self.tracks[i] = found[i].map(|b| Track {
                u: b.u,
                v: b.v,
                radius_px: b.radius_px,
            });
        }
        Ok(FrameResult { colours: out })
    }

    /// Searches `region` of the frame whose pixels are `bytes` for each of
    /// `colours`, a colour index with its own search region inside
    /// `region`, into `out`.
    fn search_region(
        &mut self,
        bytes: &[u8],
        region: Rect,
        colours: &[(usize, Rect)],
        out: &mut [Option<Search>; 3],
    ) -> Result<(), DetectError> {
        let full = Rect::new(0, 0, self.size.width, self.size.height);
        if self.params.prefilter {
            let gate = Gate::new(&self.params.bands);
            self.prefilter
                .rects(bytes, self.size.width, region, gate, &mut self.rects);
        } else {
            self.rects.clear();
            self.rects.push(region);
        }
        for &(i, _) in colours {
            out[i] = Some(Search::NONE);
        }
        for k in 0..self.rects.len() {
            let rect = self.rects[k];
            let mut converted = false;
            for &(i, own) in colours {
                let sub = rect & own;
                if sub.width <= 0 || sub.height <= 0 {
                    continue;
                }
                if !converted {
                    // Every colour's mask: a sphere's neighbours matter too.
                    self.masks
                        .compute(bytes, self.size.width, rect, &self.params.bands)?;
                    converted = true;
                }
                // Only around the colour's own pixels, with room for what its
                // search reads beside a component (outline neighbours, other
                // colours' pixels within a tile).
                let Some(lit) = self.masks.lit[i] else {
                    continue;
                };
                let room = prefilter::TILE + 1;
                let sub = sub
                    & Rect::new(
                        rect.x + lit.x - room,
                        rect.y + lit.y - room,
                        lit.width + 2 * room,
                        lit.height + 2 * room,
                    );
                if sub.width <= 0 || sub.height <= 0 {
                    continue;
                }
                let local = Rect::new(sub.x - rect.x, sub.y - rect.y, sub.width, sub.height);
                let view = Mat::roi(&self.masks.value, local)?;
                let sat = Mat::roi(&self.masks.saturation, local)?;
                let [m0, m1, m2] = &self.masks.masks;
                let (m0, m1, m2) = (
                    Mat::roi(m0, local)?,
                    Mat::roi(m1, local)?,
                    Mat::roi(m2, local)?,
                );
                let s = search::search(
                    &view,
                    &sat,
                    [&m0, &m1, &m2],
                    sub,
                    own,
                    full,
                    i,
                    &self.params,
                    &mut self.scratch,
                )?;
                if let Some(acc) = out[i].as_mut() {
                    acc.merge(s);
                }
            }
        }
        Ok(())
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
