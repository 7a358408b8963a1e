//! The look shared by every figure (font, sizes, colours, grid, legend) and
//! the rendering of one PNG file.

use std::error::Error;
use std::ops::Range;
use std::path::PathBuf;
use std::sync::OnceLock;

use plotters::chart::{ChartContext, MeshStyle, SeriesLabelPosition};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Report, ReportError, FONT_PATH};

pub(super) type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
pub(super) type DrawResult = Result<(), Box<dyn Error>>;

/// The size of a one-panel figure, in pixels.
pub(super) const FIGURE: (u32, u32) = (1000, 700);
/// The size of a three-panel figure.
pub(super) const WIDE_FIGURE: (u32, u32) = (1800, 680);

const FONT: &str = "sans-serif";
pub(super) const TITLE_SIZE: f64 = 30.0;
pub(super) const CAPTION_SIZE: f64 = 24.0;
const DESC_SIZE: f64 = 22.0;
const TICK_SIZE: f64 = 17.0;
const LEGEND_SIZE: f64 = 17.0;

/// matplotlib's "tab10" colours.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of the `i`-th series.
pub(super) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

pub(super) fn font(size: f64) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

/// Registers DejaVu Sans as "sans-serif" once per process.
fn ensure_font() -> Result<(), ReportError> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            let bytes = std::fs::read(FONT_PATH).map_err(|e| e.to_string())?;
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font(FONT, FontStyle::Normal, bytes)
                .map_err(|_| "not a usable TrueType font".to_string())
        })
        .clone()
        .map_err(|message| ReportError::Font {
            path: FONT_PATH.to_string(),
            message,
        })
}

impl Report {
    /// Renders one PNG: a white canvas of `size` handed to `draw`.
    pub(super) fn render(
        &self,
        file_name: &str,
        size: (u32, u32),
        draw: impl FnOnce(&Area) -> DrawResult,
    ) -> Result<PathBuf, ReportError> {
        let path = self.path_of(file_name)?;
        ensure_font()?;
        let result = (|| -> DrawResult {
            let root = BitMapBackend::new(&path, size).into_drawing_area();
            root.fill(&WHITE)?;
            draw(&root)?;
            root.present()?;
            Ok(())
        })();
        result.map_err(|e| ReportError::Plot {
            path: path.clone(),
            message: e.to_string(),
        })?;
        Ok(path)
    }
}

/// The title above the whole figure and a centred "no data" below it.
pub(super) fn no_data(root: &Area, title: &str) -> DrawResult {
    let body = titled(root, title)?;
    let (w, h) = body.dim_in_pixel();
    let style = font(DESC_SIZE)
        .color(&RGBColor(90, 90, 90))
        .pos(Pos::new(HPos::Center, VPos::Center));
    body.draw_text("no data", &style, (w as i32 / 2, h as i32 / 2))?;
    Ok(())
}

/// The title of a whole figure, a little below the top edge; returns the
/// area under it.
pub(super) fn titled<'a>(root: &Area<'a>, title: &str) -> Result<Area<'a>, Box<dyn Error>> {
    Ok(root.margin(10, 0, 0, 0).titled(title, font(TITLE_SIZE))?)
}

/// A chart builder with the figure's margins and label areas.
pub(super) fn builder<'a, 'b>(
    area: &'a Area<'b>,
    caption: &str,
    size: f64,
) -> ChartBuilder<'a, 'b, BitMapBackend<'b>> {
    let mut b = ChartBuilder::on(area);
    b.caption(caption, font(size))
        .margin(18)
        .x_label_area_size(62)
        .y_label_area_size(88);
    b
}

/// Axis descriptions, tick labels and a light grid.
pub(super) fn paper_mesh<'m, 'a, 'b, X: Ranged, Y: Ranged, DB: DrawingBackend>(
    mesh: &'m mut MeshStyle<'a, 'b, X, Y, DB>,
    x_desc: &str,
    y_desc: &str,
) -> &'m mut MeshStyle<'a, 'b, X, Y, DB> {
    mesh.x_desc(x_desc)
        .y_desc(y_desc)
        .axis_desc_style(font(DESC_SIZE))
        .label_style(font(TICK_SIZE))
        .bold_line_style(BLACK.mix(0.15))
        .light_line_style(BLACK.mix(0.05))
        .axis_style(BLACK.stroke_width(1))
}

/// The legend box in the upper right corner.
pub(super) fn legend<'a, 'b: 'a, X: Ranged, Y: Ranged>(
    chart: &mut ChartContext<'a, BitMapBackend<'b>, Cartesian2d<X, Y>>,
    position: SeriesLabelPosition,
) -> DrawResult {
    chart
        .configure_series_labels()
        .position(position)
        .label_font(font(LEGEND_SIZE))
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK.mix(0.4))
        .margin(12)
        .draw()?;
    Ok(())
}

/// A chart on two `f64` axes.
pub(super) type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws `points` as markers of one of four shapes (filled circle,
/// triangle, cross, open circle) so that series differ in print too; with a
/// `label`, a legend entry of the marker on a short `line` (if any).
pub(super) fn draw_markers<'a, 'b: 'a>(
    chart: &mut Chart<'a, 'b>,
    shape: usize,
    points: &[(f64, f64)],
    size: i32,
    colour: RGBColor,
    label: Option<&str>,
    line: Option<ShapeStyle>,
) -> DrawResult {
    let line = line.unwrap_or_else(|| TRANSPARENT.stroke_width(0));
    macro_rules! markers {
        ($element:ident, $size:expr, $style:expr) => {{
            let (size, style) = ($size, $style);
            let anno = chart.draw_series(points.iter().map(|&p| $element::new(p, size, style)))?;
            if let Some(label) = label {
                anno.label(label).legend(move |c| {
                    EmptyElement::at(c)
                        + PathElement::new(vec![(0, 0), (22, 0)], line)
                        + $element::new((11, 0), size, style)
                });
            }
        }};
    }
    match shape % 4 {
        0 => markers!(Circle, size, colour.filled()),
        1 => markers!(TriangleMarker, size + 1, colour.filled()),
        2 => markers!(Cross, size + 1, colour.stroke_width(2)),
        _ => markers!(Circle, size, colour.stroke_width(2)),
    }
    Ok(())
}

/// The finite (min, max) of `values`.
pub(super) fn extent(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// `lo..hi` widened by `frac` of its width on each side; never empty.
pub(super) fn padded((lo, hi): (f64, f64), frac: f64) -> Range<f64> {
    let w = hi - lo;
    if !(w.is_finite() && w > 1e-9 * lo.abs().max(hi.abs()).max(1e-300)) {
        let d = (lo.abs() * 0.1).max(1.0);
        return (lo - d)..(hi + d);
    }
    (lo - frac * w)..(hi + frac * w)
}

/// [`padded`] with room for the legend above the data: `top` of the width
/// added at the top.
pub(super) fn with_headroom(extent: (f64, f64), frac: f64, top: f64) -> Range<f64> {
    let r = padded(extent, frac);
    r.start..(r.end + top * (r.end - r.start))
}

/// Ranges for `a` and `b` with the same data units per pixel on a plot area
/// `aspect` = width / height; the shorter side is widened around its centre.
pub(super) fn equal_ranges(a: (f64, f64), b: (f64, f64), aspect: f64) -> (Range<f64>, Range<f64>) {
    let (ra, rb) = (padded(a, 0.06), padded(b, 0.06));
    let (wa, wb) = (ra.end - ra.start, rb.end - rb.start);
    let scale = (wa / aspect).max(wb); // data units per plot height
    let centre = |r: &Range<f64>| (r.start + r.end) / 2.0;
    let around = |c: f64, w: f64| (c - w / 2.0)..(c + w / 2.0);
    (
        around(centre(&ra), scale * aspect),
        around(centre(&rb), scale),
    )
}

/// A short number for legends: three significant digits or so.
pub(super) fn short(v: f64) -> String {
    match v.abs() {
        a if a >= 100.0 => format!("{v:.1}"),
        a if a >= 1.0 => format!("{v:.2}"),
        _ => format!("{v:.3}"),
    }
}

/// A legend swatch: a short line.
pub(super) fn swatch_line(c: (i32, i32), style: ShapeStyle) -> PathElement<(i32, i32)> {
    PathElement::new(vec![(c.0, c.1), (c.0 + 22, c.1)], style)
}
