//! Renders a frame from each default camera and a checkerboard view, and
//! saves them as PNGs (default directory `/tmp`) to look at.
//!
//! `cargo run -p paul-twin --example render-snapshot -- [dir] [bend_deg] [azimuth_deg]`
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use paul_twin::render::{
    default_cameras, demo_arm, BoardPose, CameraRenderer, Checkerboard, Frame, RenderParams, Scene,
    AIM_POINT,
};

fn save(frame: &Frame, path: &Path) -> Result<(), Box<dyn std::error::Error>> {
    let mut enc = png::Encoder::new(
        BufWriter::new(File::create(path)?),
        frame.width,
        frame.height,
    );
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.write_header()?.write_image_data(&frame.to_rgb())?;
    println!("wrote {}", path.display());
    Ok(())
}

/// A `size`-pixel square around `centre`, magnified `zoom` times.
fn crop(frame: &Frame, centre: [f64; 2], size: u32, zoom: u32) -> Frame {
    let mut out = Frame::new(size * zoom, size * zoom);
    let x0 = (centre[0] as i64 - size as i64 / 2).clamp(0, (frame.width - size) as i64) as u32;
    let y0 = (centre[1] as i64 - size as i64 / 2).clamp(0, (frame.height - size) as i64) as u32;
    for y in 0..size * zoom {
        for x in 0..size * zoom {
            let p = frame.bgr(x0 + x / zoom, y0 + y / zoom);
            let i = ((y * size * zoom + x) * 3) as usize;
            out.data[i..i + 3].copy_from_slice(&p);
        }
    }
    out
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = PathBuf::from(args.first().map_or("/tmp", String::as_str));
    let bend: f64 = args.get(1).map_or(Ok(30.0), |s| s.parse())?;
    let azimuth: f64 = args.get(2).map_or(Ok(200.0), |s| s.parse())?;
    let (body, spheres) = demo_arm(bend, azimuth);
    let scene = Scene::new(spheres, [255, 255, 255], &body);
    let board = Checkerboard::default();
    for (i, cam) in default_cameras().into_iter().enumerate() {
        let r = CameraRenderer::new(cam, RenderParams::with_seed(i as u64))?;
        let frame = r.render(&scene, 0)?;
        save(&frame, &dir.join(format!("paul-cam{i}.png")))?;
        let c = r
            .camera()
            .project(spheres.green)
            .ok_or("green is behind the camera")?;
        save(
            &crop(&frame, c, 160, 4),
            &dir.join(format!("paul-cam{i}-spheres.png")),
        )?;
        let pose = BoardPose::facing(&board, r.camera(), AIM_POINT, [25.0, -20.0], 10.0);
        let mut frame = Frame::new(0, 0);
        let view = r.render_checkerboard(&board, &pose, 0, &mut frame)?;
        println!("cam{i} board fully visible: {}", view.all_visible);
        save(&frame, &dir.join(format!("paul-cam{i}-board.png")))?;
        let corner = view.corners_px[0];
        save(
            &crop(&frame, corner, 40, 12),
            &dir.join(format!("paul-cam{i}-corner.png")),
        )?;
        println!("cam{i} first inner corner at {corner:?}");
    }
    Ok(())
}
