//! The static background of a camera, computed once: a dim lab wall with a
//! vertical gradient and vignetting, a few seeded dim clutter shapes, the
//! rig's cube frame (20 mm aluminium profiles), its mounting plate and a
//! faint grid on the cube's floor. Everything is dim or grey, so nothing in
//! it passes the beacon detector's colour thresholds.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::camera::Camera;
use super::draw::Canvas;
use super::drawlist::{DrawList, SphereLook};
use super::presets::CUBE_MM;

/// Radius of the cube's profiles, mm.
const PROFILE_RADIUS_MM: f64 = 10.0;
/// Spacing of the floor grid inside the cube's bottom profiles, mm.
const GRID_MM: f64 = 50.0;

/// The background of `cam`'s frames, BGR8 without noise.
pub fn render_background(cam: &Camera, seed: u64) -> Vec<u8> {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut data = vec![0u8; w * h * 3];
    wall(&mut data, w, h);
    let mut canvas = Canvas {
        data: &mut data,
        width: w,
        height: h,
        noise: None,
    };
    clutter(&mut canvas, seed);
    mount_plate(&mut canvas, cam);
    let mut list = DrawList::default();
    let half = CUBE_MM / 2.0;
    let mut x = -half + GRID_MM;
    while x < half - 1e-9 {
        for line in [
            [[x, -half, -CUBE_MM], [x, half, -CUBE_MM]],
            [[-half, x, -CUBE_MM], [half, x, -CUBE_MM]],
        ] {
            list.tube(cam, &line, 1.0, [62.0, 64.0, 64.0]);
        }
        x += GRID_MM;
    }
    for [a, b] in cube_edges(half) {
        // Each profile runs to the far side of the ones it meets.
        let d = [0, 1, 2].map(|k| (b[k] - a[k]) / CUBE_MM * PROFILE_RADIUS_MM);
        let (a, b) = (
            [0, 1, 2].map(|k| a[k] - d[k]),
            [0, 1, 2].map(|k| b[k] + d[k]),
        );
        list.tube(cam, &[a, b], PROFILE_RADIUS_MM, [100.0, 100.0, 104.0]);
    }
    let look = SphereLook {
        glow_gain: 0.0,
        glow_extent: 0.0,
    };
    list.draw(&mut canvas, look);
    data
}

/// A grey wall, lighter at the top, with vignetting.
fn wall(data: &mut [u8], w: usize, h: usize) {
    let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
    let norm = 1.0 / (cx * cx + cy * cy);
    for y in 0..h {
        let fy = y as f32 / h as f32;
        let base = [50.0 - 16.0 * fy, 52.0 - 18.0 * fy, 55.0 - 22.0 * fy];
        let dy2 = (y as f32 - cy).powi(2);
        let row = &mut data[y * w * 3..(y + 1) * w * 3];
        for (x, px) in row.chunks_exact_mut(3).enumerate() {
            let v = 1.0 - 0.35 * ((x as f32 - cx).powi(2) + dy2) * norm;
            for c in 0..3 {
                px[c] = (base[c] * v) as u8;
            }
        }
    }
}

/// A few dim, grey-ish rectangles (shelves, boxes, a monitor), seeded.
fn clutter(canvas: &mut Canvas, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xc1u64.rotate_left(40));
    let (w, h) = (canvas.width as f64, canvas.height as f64);
    for _ in 0..7 {
        let (cx, cy) = (rng.gen_range(0.0..w), rng.gen_range(0.0..h));
        let (hw, hh) = (rng.gen_range(30.0..260.0), rng.gen_range(20.0..160.0));
        let a: f64 = rng.gen_range(-0.3..0.3);
        let (s, c) = a.sin_cos();
        let pts = [[-hw, -hh], [hw, -hh], [hw, hh], [-hw, hh]]
            .map(|[x, y]| [cx + c * x - s * y, cy + s * x + c * y]);
        let grey: f32 = rng.gen_range(22.0..78.0);
        let tint = [0, 1, 2].map(|_| grey + rng.gen_range(-6.0..6.0));
        canvas.convex_polygon(&pts, tint);
    }
}

/// The dark plate the arm hangs from, at the top of the cube.
fn mount_plate(canvas: &mut Canvas, cam: &Camera) {
    let s = 70.0;
    let corners = [[-s, -s, 0.0], [s, -s, 0.0], [s, s, 0.0], [-s, s, 0.0]];
    let pts: Option<Vec<[f64; 2]>> = corners.iter().map(|&p| cam.project(p)).collect();
    if let Some(pts) = pts {
        canvas.convex_polygon(&pts, [38.0, 38.0, 40.0]);
    }
}

/// The 12 edges of the cube frame.
fn cube_edges(half: f64) -> Vec<[[f64; 3]; 2]> {
    let corner = |i: usize| {
        [
            if i & 1 == 0 { -half } else { half },
            if i & 2 == 0 { -half } else { half },
            if i & 4 == 0 { -CUBE_MM } else { 0.0 },
        ]
    };
    let mut edges = Vec::with_capacity(12);
    for i in 0..8 {
        for bit in [1, 2, 4] {
            if i & bit == 0 {
                edges.push([corner(i), corner(i | bit)]);
            }
        }
    }
    edges
}
