//! `cargo bench -p paul-vision --bench detect`: the detector's median time per rendered
//! 1920×1080 frame in tracking mode and in full-frame mode, against the
//! paper's method in the same run (full-frame HSV threshold per colour, then
//! OpenCV's MSER and the least eccentric region), and against the detector
//! without its prefilter (every pixel of a region converted to HSV). One
//! OpenCV thread, as one camera process runs (`PAUL_BENCH_THREADS=N` to try
//! another count). The last line has the three figures and the ratios.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed run

use std::hint::black_box;
use std::time::Instant;

use opencv::core::{self, Mat, Point, Rect, Scalar, Vec3b, Vector};
use opencv::features2d::MSER;
use opencv::imgproc;
use opencv::prelude::*;

use paul_common::msg::{Sphere, Spheres};
use paul_twin::render::{default_cameras, CameraRenderer, Frame, RenderParams, Scene};
use paul_vision::detect::{Detector, DetectorParams, HsvBand, Mode};

/// Frames of one scene (each its own noise), spheres apart, body above.
fn frames(n: u64) -> Vec<Frame> {
    let r = CameraRenderer::new(default_cameras()[0].clone(), RenderParams::with_seed(3)).unwrap();
    let spheres = Spheres {
        green: [60.0, -40.0, -380.0],
        red: [110.0, -90.0, -330.0],
        blue: [10.0, 10.0, -300.0],
    };
    let body: Vec<[f64; 3]> = (0..=10)
        .map(|i| [6.0 * i as f64, -4.0 * i as f64, -30.0 * i as f64])
        .collect();
    (0..n)
        .map(|seq| {
            r.render(&Scene::new(spheres, [255; 3], &body), seq)
                .unwrap()
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Median ms per frame of `detector` over `rounds` passes of `frames`.
fn time_detector(det: &mut Detector, frames: &[Frame], rounds: usize, want: Mode) -> f64 {
    let mut times = Vec::new();
    for _ in 0..rounds {
        for f in frames {
            let t0 = Instant::now();
            let res = det.detect_bgr(&f.data, f.width, f.height).unwrap();
            times.push(t0.elapsed().as_secs_f64() * 1e3);
            assert_eq!(res.mode(), want, "every frame searched as intended");
            assert_eq!(res.blobs().len(), 3, "all three spheres found");
        }
    }
    median(times)
}

/// The paper's detector for one frame: HSV over the full frame, per colour
/// the band's mask, MSER regions, the least eccentric one's centre.
fn paper(frame: &Frame, mser: &mut core::Ptr<MSER>) -> Vec<Option<[f64; 2]>> {
    let mat = Mat::new_rows_cols_with_bytes::<Vec3b>(
        frame.height as i32,
        frame.width as i32,
        &frame.data,
    )
    .unwrap();
    let mut hsv = Mat::default();
    imgproc::cvt_color_def(&mat, &mut hsv, imgproc::COLOR_BGR2HSV).unwrap();
    let mut out = Vec::new();
    for sphere in Sphere::ALL {
        let band = HsvBand::default_for(sphere);
        let mut mask = Mat::default();
        let mut scratch = [Mat::default(), Mat::default()];
        band.mask(&hsv, &mut mask, &mut scratch).unwrap();
        let mut regions: Vector<Vector<Point>> = Vector::new();
        let mut boxes: Vector<Rect> = Vector::new();
        mser.detect_regions(&mask, &mut regions, &mut boxes)
            .unwrap();
        let mut best: Option<(f64, [f64; 2])> = None;
        for region in regions.iter() {
            let n = region.len() as f64;
            if n < 12.0 {
                continue;
            }
            let (mut sx, mut sy) = (0.0, 0.0);
            for p in region.iter() {
                sx += f64::from(p.x);
                sy += f64::from(p.y);
            }
            let (mx, my) = (sx / n, sy / n);
            let (mut cxx, mut cyy, mut cxy) = (0.0, 0.0, 0.0);
            for p in region.iter() {
                let (dx, dy) = (f64::from(p.x) - mx, f64::from(p.y) - my);
                cxx += dx * dx;
                cyy += dy * dy;
                cxy += dx * dy;
            }
            let (a, b, c) = (cxx / n, cyy / n, cxy / n);
            let root = ((a - b).powi(2) / 4.0 + c * c).sqrt();
            let (l1, l2) = ((a + b) / 2.0 + root, (a + b) / 2.0 - root);
            let ecc = if l1 > 0.0 {
                (1.0 - l2 / l1).max(0.0).sqrt()
            } else {
                1.0
            };
            if best.is_none_or(|(e, _)| ecc < e) {
                best = Some((ecc, [mx, my]));
            }
        }
        out.push(best.map(|b| b.1));
    }
    out
}

/// Median tracking and full-frame times of the detector with `params`.
fn time_both(params: &DetectorParams, frames: &[Frame], rounds: [usize; 2]) -> (f64, f64) {
    let mut tracking = Detector::new(params.clone());
    tracking
        .detect_bgr(&frames[0].data, frames[0].width, frames[0].height)
        .unwrap();
    let t_track = time_detector(&mut tracking, frames, rounds[0], Mode::Tracking);
    let mut full = Detector::new(DetectorParams {
        tracking: false,
        ..params.clone()
    });
    let t_full = time_detector(&mut full, frames, rounds[1], Mode::Full);
    (t_track, t_full)
}

fn main() {
    let threads = std::env::var("PAUL_BENCH_THREADS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(1);
    opencv::core::set_num_threads(threads).unwrap();
    let frames = frames(20);
    let _ = Scalar::default();
    // PAUL_BENCH_PROFILE=tracking|full: only that mode, many frames, for a
    // profiler (`perf record`).
    if let Ok(mode) = std::env::var("PAUL_BENCH_PROFILE") {
        let params = DetectorParams {
            tracking: mode != "full",
            ..DetectorParams::default()
        };
        let want = if params.tracking {
            Mode::Tracking
        } else {
            Mode::Full
        };
        let mut det = Detector::new(params);
        det.detect_bgr(&frames[0].data, frames[0].width, frames[0].height)
            .unwrap();
        let t = time_detector(&mut det, &frames, 200, want);
        println!("{mode}: {t:.3} ms/frame");
        return;
    }

    let (t_track, t_full) = time_both(&DetectorParams::default(), &frames, [50, 20]);
    println!(
        "detector, tracking:   {t_track:8.3} ms/frame (median of {} frames)",
        frames.len() * 50
    );
    println!(
        "detector, full frame: {t_full:8.3} ms/frame (median of {} frames)",
        frames.len() * 20
    );
    let whole = DetectorParams {
        prefilter: false,
        ..DetectorParams::default()
    };
    let (w_track, w_full) = time_both(&whole, &frames, [10, 3]);
    println!(
        "without the prefilter (whole regions to HSV): tracking {w_track:.3} ms, full frame {w_full:.3} ms ({:.1}x, {:.1}x slower)",
        w_track / t_track,
        w_full / t_full
    );

    let mut mser = MSER::create_def().unwrap();
    let mut times = Vec::new();
    for f in frames.iter().take(8) {
        let t0 = Instant::now();
        let found = black_box(paper(f, &mut mser));
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        assert!(
            found.iter().all(Option::is_some),
            "the baseline finds the spheres too"
        );
    }
    let t_paper = median(times);
    println!("paper baseline (full-frame HSV + MSER, least eccentric): {t_paper:8.3} ms/frame (median of 8 frames)");
    println!(
        "detect 1080p: tracking {t_track:.3} ms, full frame {t_full:.3} ms, paper baseline {t_paper:.1} ms; baseline/tracking {:.0}x, baseline/full {:.1}x, full/tracking {:.1}x",
        t_paper / t_track,
        t_paper / t_full,
        t_full / t_track
    );
}
