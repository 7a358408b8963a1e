//! Frame-render timings of the virtual cameras, printed (never asserted):
//! the renderer against a naive per-pixel baseline in the same run, plus the
//! one-off costs (building a renderer, a checkerboard view).
//!
//! `cargo bench -p paul-twin --bench render [-- frames]`
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use paul_twin::render::{
    default_cameras, demo_arm, BoardPose, Camera, CameraRenderer, Checkerboard, Frame,
    RenderParams, Scene, SphereColor, AIM_POINT,
};

/// Mean, median, 99th percentile and worst of some durations, ms.
fn stats(mut t: Vec<Duration>) -> [f64; 4] {
    t.sort();
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    let q = |p: f64| ms(t[((t.len() - 1) as f64 * p).round() as usize]);
    let mean = t.iter().map(|&d| ms(d)).sum::<f64>() / t.len() as f64;
    [mean, q(0.5), q(0.99), ms(t[t.len() - 1])]
}

/// The arm sweeping around: frame `k`'s shape.
fn pose(k: usize) -> (Vec<[f64; 3]>, paul_common::msg::Spheres) {
    let k = k as f64;
    demo_arm(22.0 + 15.0 * (k / 17.0).sin(), 3.0 * k)
}

/// (depth, a, b, ra, rb, colour, glow): spheres are capsules with a = b.
type NaivePrim = (f64, [f64; 2], [f64; 2], f64, f64, [f64; 3], bool);

/// The naive way: every pixel of the frame tests every primitive, in depth
/// order, and draws its own noise from an RNG.
fn render_naive(
    cam: &Camera,
    background: &[u8],
    scene: &Scene,
    rng: &mut ChaCha8Rng,
    out: &mut Frame,
) {
    let eye = cam.centre();
    let d = |p: [f64; 3]| {
        ((p[0] - eye[0]).powi(2) + (p[1] - eye[1]).powi(2) + (p[2] - eye[2]).powi(2)).sqrt()
    };
    let disc = |p: [f64; 3], r: f64| -> Option<([f64; 2], f64)> {
        let pc = cam.to_camera(p);
        let c = cam.project_camera(pc)?;
        let e = cam.project_camera([pc[0] + r, pc[1], pc[2]])?;
        Some((c, (e[0] - c[0]).hypot(e[1] - c[1])))
    };
    let mut prims: Vec<NaivePrim> = Vec::new();
    for w in scene.body.windows(2) {
        if let (Some((a, ra)), Some((b, rb))) = (
            disc(w[0], scene.body_radius_mm),
            disc(w[1], scene.body_radius_mm),
        ) {
            let mid = [0, 1, 2].map(|k| (w[0][k] + w[1][k]) / 2.0);
            prims.push((d(mid), a, b, ra, rb, [150.0, 160.0, 168.0], false));
        }
    }
    for c in SphereColor::ALL {
        let p = c.centre(&scene.spheres);
        if let Some((uv, r)) = disc(p, scene.sphere_radius_mm) {
            let lit = c.brightness(scene.led_rgb) as f64 / 255.0;
            let col = paul_twin::render::sphere_bgr(c).map(|h| 255.0 * h as f64 * lit);
            prims.push((d(p), uv, uv, r, r, col, lit > 0.0));
        }
    }
    prims.sort_by(|a, b| b.0.total_cmp(&a.0));
    out.resize(cam.width, cam.height);
    let w = cam.width as usize;
    for y in 0..cam.height as usize {
        for x in 0..w {
            let i = (y * w + x) * 3;
            let mut px = [0, 1, 2].map(|c| background[i + c] as f64);
            for &(_, a, b, ra, rb, col, glow) in &prims {
                let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
                let (qx, qy) = (x as f64 - a[0], y as f64 - a[1]);
                let t = ((qx * dx + qy * dy) / (dx * dx + dy * dy).max(1e-12)).clamp(0.0, 1.0);
                let dist = (qx - t * dx).hypot(qy - t * dy);
                let r = ra + t * (rb - ra);
                if dist <= r {
                    px = col;
                } else if glow {
                    let g = 0.7 * (-(dist - r) / (0.5 * r)).exp();
                    px = [0, 1, 2].map(|c| (px[c] + col[c] * g).min(255.0));
                }
            }
            for (o, v) in out.data[i..i + 3].iter_mut().zip(px) {
                // Box–Muller per channel: the per-pixel RNG the table avoids.
                let (u1, u2): (f64, f64) = (rng.gen_range(f64::EPSILON..1.0), rng.gen());
                let n = 2.5 * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                *o = (v + n).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

fn main() {
    let frames: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(400);
    let naive_frames = (frames / 20).max(5);
    let cam = default_cameras()[0].clone();
    println!(
        "virtual camera render, {}x{}, one core",
        cam.width, cam.height
    );

    let t0 = Instant::now();
    let r = CameraRenderer::new(cam.clone(), RenderParams::with_seed(1)).expect("valid defaults");
    let build = t0.elapsed();

    let poses: Vec<_> = (0..frames).map(pose).collect();
    let mut out = Frame::new(cam.width, cam.height);
    for (k, (body, spheres)) in poses.iter().take(10).enumerate() {
        r.render_into(&Scene::new(*spheres, [255; 3], body), k as u64, &mut out)
            .unwrap();
    }
    let mut fast = Vec::with_capacity(frames);
    for (k, (body, spheres)) in poses.iter().enumerate() {
        let scene = Scene::new(*spheres, [255; 3], body);
        let t = Instant::now();
        r.render_into(&scene, k as u64, &mut out).unwrap();
        fast.push(t.elapsed());
    }
    std::hint::black_box(&out);
    let far = [[0.0, 0.0, 5000.0]; 2];
    let empty = Scene::new(
        paul_common::msg::Spheres {
            green: far[0],
            red: far[0],
            blue: far[0],
        },
        [0; 3],
        &[],
    );
    let mut base = Vec::with_capacity(frames);
    for k in 0..frames {
        let t = Instant::now();
        r.render_into(&empty, k as u64, &mut out).unwrap();
        base.push(t.elapsed());
    }
    std::hint::black_box(&out);

    let mut body_only = Vec::with_capacity(frames);
    let mut spheres_only = Vec::with_capacity(frames);
    for (k, (body, spheres)) in poses.iter().enumerate() {
        let scenes = [
            (Scene::new(empty.spheres, [0; 3], body), &mut body_only),
            (Scene::new(*spheres, [255; 3], &[]), &mut spheres_only),
        ];
        for (scene, times) in scenes {
            let t = Instant::now();
            r.render_into(&scene, k as u64, &mut out).unwrap();
            times.push(t.elapsed());
        }
    }
    std::hint::black_box(&out);

    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut naive = Vec::with_capacity(naive_frames);
    for (body, spheres) in poses.iter().take(naive_frames) {
        let scene = Scene::new(*spheres, [255; 3], body);
        let t = Instant::now();
        render_naive(&cam, r.background(), &scene, &mut rng, &mut out);
        naive.push(t.elapsed());
    }
    std::hint::black_box(&out);

    let board = Checkerboard::default();
    let mut boards = Vec::new();
    for k in 0..5 {
        let tilt = [10.0 * k as f64 - 20.0, 15.0 - 7.0 * k as f64];
        let pose = BoardPose::facing(&board, r.camera(), AIM_POINT, tilt, 5.0 * k as f64);
        let t = Instant::now();
        r.render_checkerboard(&board, &pose, k, &mut out).unwrap();
        boards.push(t.elapsed());
    }

    println!(
        "{:<34} {:>8} {:>8} {:>8} {:>8}",
        "ms per frame", "mean", "p50", "p99", "max"
    );
    for (name, t) in [
        (format!("renderer ({frames} frames)"), fast),
        ("  background + noise only".to_string(), base),
        ("  background + noise + body".to_string(), body_only),
        ("  background + noise + spheres".to_string(), spheres_only),
        (format!("naive per-pixel ({naive_frames} frames)"), naive),
        ("checkerboard view (5 poses)".to_string(), boards),
    ] {
        let [mean, p50, p99, max] = stats(t);
        println!("{name:<34} {mean:>8.2} {p50:>8.2} {p99:>8.2} {max:>8.2}");
    }
    println!(
        "building a renderer (background, noise table): {:.1} ms",
        build.as_secs_f64() * 1e3
    );
}
