//! Rendering tests: every figure is written, reads back as a PNG of the
//! expected size, and has drawn content in several colours.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use super::style::{FIGURE, WIDE_FIGURE};
use super::*;

/// Width, height and the distinct colours (RGB) of a PNG file.
fn read_png(path: &Path) -> (u32, u32, HashSet<[u8; 3]>) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert!(channels >= 3, "{:?}", info.color_type);
    let colours = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width, info.height, colours)
}

/// The file is a PNG of `size`, mostly white, with content in colour.
fn check_figure(path: &Path, size: (u32, u32), min_colours: usize) {
    let (w, h, colours) = read_png(path);
    assert_eq!((w, h), size, "{}", path.display());
    assert!(colours.contains(&[255, 255, 255]), "white background");
    assert!(colours.contains(&[0, 0, 0]), "black text and axes");
    let saturated = colours
        .iter()
        .filter(|c| c.iter().max().unwrap() - c.iter().min().unwrap() > 60)
        .count();
    assert!(
        saturated >= min_colours,
        "{}: {saturated} coloured shades",
        path.display()
    );
}

fn sample(n: usize, seed: u64) -> Vec<f64> {
    // a deterministic skewed sample: errors of a few mm
    let mut x = seed;
    (0..n)
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let u = (x >> 11) as f64 / (1u64 << 53) as f64;
            -3.0 * (1.0 - u).ln()
        })
        .collect()
}

fn report() -> (tempfile::TempDir, Report) {
    let dir = tempfile::tempdir().unwrap();
    let report = Report::create(dir.path()).unwrap();
    (dir, report)
}

/// A report in `$REPORT_DEMO` when set (kept, to look at the figures), else
/// in a temporary folder.
fn demo_report() -> (Option<tempfile::TempDir>, Report) {
    match std::env::var_os("REPORT_DEMO") {
        Some(dir) => (None, Report::create(Path::new(&dir)).unwrap()),
        None => {
            let (dir, r) = report();
            (Some(dir), r)
        }
    }
}

/// Renders one figure of each kind, as an experiment would, into `r`;
/// returns each file with its expected size and minimum coloured shades.
fn render_all(r: &Report) -> Vec<(PathBuf, (u32, u32), usize)> {
    let mut out = Vec::new();
    let mut errors = sample(500, 1);
    errors.push(f64::NAN);
    let p = r.histogram(
        "histogram.png",
        "Position error of the forward model",
        "error (mm)",
        &errors,
        1.0,
    );
    out.push((p.unwrap(), FIGURE, 3));

    let groups: Vec<(String, Vec<f64>)> = (0..4)
        .map(|i| {
            (
                format!("{} g", i * 50),
                sample(60, i + 2).iter().map(|v| v + i as f64).collect(),
            )
        })
        .collect();
    let p = r.box_plot(
        "box_plot.png",
        "Error against payload",
        "error (mm)",
        &groups,
    );
    out.push((p.unwrap(), FIGURE, 4));

    let series: Vec<Series> = (0..3)
        .map(|k| {
            let curve = |t: f64| (k + 1) as f64 * 8.0 * t / (1.0 + t);
            Series::new(
                format!("segment {}", k + 1),
                (0..10).map(|t| (t as f64 * 0.5, curve(t as f64))).collect(),
            )
        })
        .collect();
    let p = r.lines(
        "lines.png",
        "Bending angle against inflation time",
        "inflation time (s)",
        "bending angle (°)",
        &series,
    );
    out.push((p.unwrap(), FIGURE, 3));

    let sweep: Vec<(f64, f64, f64)> = (1..8)
        .map(|k| (k as f64 * 10.0, 5.0 / k as f64 + 1.0, 0.5))
        .collect();
    let p = r.sweep(
        "sweep.png",
        "Error against training set size",
        "training samples (%)",
        "mean error (mm)",
        &sweep,
    );
    out.push((p.unwrap(), FIGURE, 1));

    let cloud = |seed: u64, n: usize| -> Vec<[f64; 3]> {
        let s = sample(3 * n, seed);
        s.chunks(3)
            .map(|c| [c[0] * 20.0 - 60.0, c[1] * 15.0, -200.0 + c[2] * 10.0])
            .collect()
    };
    let groups = vec![
        ("dataset".to_string(), cloud(7, 400)),
        ("simulated".to_string(), cloud(8, 300)),
    ];
    let p = r.scatter_views("scatter_views.png", "Workspace of the arm", &groups);
    out.push((p.unwrap(), WIDE_FIGURE, 2));

    let targets: Vec<[f64; 3]> = (0..12)
        .map(|i| {
            let a = i as f64 / 12.0 * std::f64::consts::TAU;
            [60.0 * a.cos(), 60.0 * a.sin(), -220.0]
        })
        .collect();
    let off = |d: f64| {
        targets
            .iter()
            .map(|t| [t[0] + d, t[1] - d / 2.0, t[2]])
            .collect()
    };
    let reached = vec![
        ("paper".to_string(), off(6.0)),
        ("gp".to_string(), off(-2.0)),
    ];
    let p = r.targets_reached(
        "targets_reached.png",
        "Inverse kinematics on a plane",
        &targets,
        &reached,
    );
    out.push((p.unwrap(), FIGURE, 2));
    out
}

/// Every figure renders, and `report.md` shows each: `REPORT_DEMO=/tmp/report-demo
/// cargo test -p paul-lab every_figure_renders` keeps them to look at.
#[test]
fn every_figure_renders() {
    let (_dir, r) = demo_report();
    let files = render_all(&r);
    let mut md = Markdown::new();
    md.heading(1, "Every figure of the reports");
    for (path, size, colours) in &files {
        check_figure(path, *size, *colours);
        let name = path.file_name().unwrap().to_string_lossy();
        md.heading(2, &name).image(&name, &name);
    }
    let text = std::fs::read_to_string(r.markdown(&md).unwrap()).unwrap();
    for (path, _, _) in &files {
        let name = path.file_name().unwrap().to_string_lossy();
        assert!(text.contains(&format!("]({name})")), "{name} in:\n{text}");
    }
}

#[test]
fn empty_and_degenerate_inputs_do_not_panic() {
    let (_dir, r) = report();
    let nan = f64::NAN;
    let figures = [
        r.histogram("h0.png", "t", "x", &[], 1.0),
        r.histogram("h1.png", "t", "x", &[nan, nan], 1.0),
        r.histogram("h2.png", "t", "x", &[3.0, 3.0], 0.0),
        r.box_plot("b0.png", "t", "y", &[]),
        r.box_plot(
            "b1.png",
            "t",
            "y",
            &[("a".into(), vec![]), ("b".into(), vec![2.0])],
        ),
        r.lines("l0.png", "t", "x", "y", &[]),
        r.lines(
            "l1.png",
            "t",
            "x",
            "y",
            &[Series::new("a", vec![(nan, 1.0), (1.0, 1.0)])],
        ),
        r.sweep("s0.png", "t", "x", "y", &[]),
        r.sweep("s1.png", "t", "x", "y", &[(1.0, 2.0, nan)]),
        r.scatter_views("v0.png", "t", &[]),
        r.scatter_views(
            "v1.png",
            "t",
            &[("a".into(), vec![[1.0, 2.0, 3.0], [nan, 0.0, 0.0]])],
        ),
        r.targets_reached("t0.png", "t", &[], &[]),
        r.targets_reached("t1.png", "t", &[[0.0, 0.0, 0.0]], &[("a".into(), vec![])]),
    ];
    for f in figures {
        let (w, h, colours) = read_png(&f.unwrap());
        assert!(w >= FIGURE.0 && h >= 600);
        assert!(colours.len() > 2, "text drawn");
    }
}

#[test]
fn bad_file_name_is_an_error() {
    let (_dir, r) = report();
    let err = r.histogram("../h.png", "t", "x", &[1.0], 1.0).unwrap_err();
    assert!(matches!(err, ReportError::FileName(_)));
}
