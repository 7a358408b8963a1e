use paul_camera::detect::*;
use paul_common::msg::{Sphere, Spheres};
use paul_sim::render::*;
fn main() {
    let wf: f64 = std::env::var("WF").ok().and_then(|v| v.parse().ok()).unwrap_or(0.6);
    let vmin: u8 = std::env::var("VMIN").ok().and_then(|v| v.parse().ok()).unwrap_or(90);
    for led in [255u8, 77] {
        let (mut se, mut n, mut worst) = (0.0, 0, 0.0f64);
        for (ci, cam) in default_cameras().into_iter().enumerate() {
            let r = CameraRenderer::new(cam, RenderParams::with_seed(11 + ci as u64)).unwrap();
            for k in 0..12 {
                let a = k as f64 * 0.5;
                let (x, y) = (120.0 * a.cos(), 120.0 * a.sin());
                let spheres = Spheres { green: [x, y, -380.0], red: [x + 50.0, y - 50.0, -330.0], blue: [x - 50.0, y + 50.0, -300.0] };
                let body: Vec<[f64; 3]> = if std::env::var("NOBODY").is_ok() { vec![] } else { (0..=10).map(|i| [x * i as f64 / 10.0, y * i as f64 / 10.0, -30.0 * i as f64]).collect() };
                let f = r.render(&Scene::new(spheres, [led; 3], &body), k).unwrap();
                let mut p = DetectorParams::default();
                p.weight_floor = wf;
                for b in &mut p.bands { b.val_min = vmin; }
                let mut det = Detector::new(p);
                let res = det.detect_bgr(&f.data, f.width, f.height).unwrap();
                for (i, c) in Sphere::ALL.iter().enumerate() {
                    let t = r.camera().project(c.centre(&spheres)).unwrap();
                    match res.colours[i].detection {
                        Some(d) => { let e = (d.u - t[0]).hypot(d.v - t[1]); se += e * e; n += 1; worst = worst.max(e); if e > 0.5 { println!("  cam{ci} k{k} {c:?} e {e:.2} r {:.1} area {} score {:.2} d=({:.2},{:.2})", d.radius_px, d.area_px, d.score, d.u-t[0], d.v-t[1]); } }
                        None => println!("cam{ci} k{k} {c:?} missing (cands {})", res.colours[i].candidates),
                    }
                }
            }
        }
        println!("led {led} wf {wf} vmin {vmin}: rms {:.3} px worst {:.3} over {n}", (se / n as f64).sqrt(), worst);
    }
}
