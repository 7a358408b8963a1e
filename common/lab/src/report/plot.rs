//! One-panel figures: histogram, box plot, lines and parameter sweep.

use std::ops::Range;
use std::path::PathBuf;

use plotters::chart::SeriesLabelPosition;
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::prelude::*;

use super::stats::{histogram_bins, mean, median, BoxStats};
use super::style::*;
use super::{Report, ReportError, Series};

/// The x axis of a box plot: group `i` at `i`, a tick at each group.
struct GroupAxis(usize);

impl Ranged for GroupAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        let r = self.range();
        let t = (value - r.start) / (r.end - r.start);
        limit.0 + (t * f64::from(limit.1 - limit.0)).round() as i32
    }

    fn key_points<H: KeyPointHint>(&self, hint: H) -> Vec<f64> {
        if hint.max_num_points() == 0 {
            return Vec::new();
        }
        (0..self.0).map(|i| i as f64).collect()
    }

    fn range(&self) -> Range<f64> {
        -0.6..(self.0 as f64 - 0.4)
    }
}

impl Report {
    /// A histogram of `values` with bins `bin_width` wide (a bad width is
    /// replaced by an automatic one) and vertical lines at the mean and the
    /// median, their values in the legend.
    pub fn histogram(
        &self,
        file_name: &str,
        title: &str,
        x_label: &str,
        values: &[f64],
        bin_width: f64,
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, FIGURE, |root| {
            let (width, bins) = histogram_bins(values, bin_width);
            let (Some(m), Some(med), Some(first), Some(last)) =
                (mean(values), median(values), bins.first(), bins.last())
            else {
                return no_data(root, title);
            };
            let n: usize = bins.iter().map(|b| b.1).sum();
            let top = bins.iter().map(|b| b.1).max().unwrap_or(1).max(1) as f64 * 1.15;
            let x = padded((first.0, last.0 + width), 0.03);
            let mut chart = builder(root, title, TITLE_SIZE).build_cartesian_2d(x, 0.0..top)?;
            paper_mesh(&mut chart.configure_mesh(), x_label, "count")
                .y_label_formatter(&|v| format!("{v:.0}"))
                .draw()?;
            let fill = colour(0).mix(0.75);
            chart
                .draw_series(bins.iter().map(|&(left, count)| {
                    Rectangle::new([(left, 0.0), (left + width, count as f64)], fill.filled())
                }))?
                .label(format!("values (n = {n})"))
                .legend(move |(x, y)| Rectangle::new([(x, y - 7), (x + 22, y + 7)], fill.filled()));
            chart.draw_series(bins.iter().filter(|b| b.1 > 0).map(|&(left, count)| {
                Rectangle::new([(left, 0.0), (left + width, count as f64)], BLACK.mix(0.6))
            }))?;
            for (value, name, c) in [(m, "mean", colour(3)), (med, "median", colour(2))] {
                let style = c.stroke_width(3);
                let line = [(value, 0.0), (value, top / 1.15)];
                let anno = if name == "mean" {
                    chart.draw_series(LineSeries::new(line, style))?
                } else {
                    chart.draw_series(DashedLineSeries::new(line, 12, 7, style))?
                };
                anno.label(format!("{name} = {}", short(value)))
                    .legend(move |c| swatch_line(c, style));
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)
        })
    }

    /// Box plots side by side, one per group: box Q1–Q3, median line,
    /// whiskers to the furthest values within 1.5 IQR, outliers as crosses,
    /// the mean as a triangle.
    pub fn box_plot(
        &self,
        file_name: &str,
        title: &str,
        y_label: &str,
        groups: &[(String, Vec<f64>)],
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, FIGURE, |root| {
            let boxes: Vec<(f64, BoxStats)> = groups
                .iter()
                .enumerate()
                .filter_map(|(i, (_, v))| Some((i as f64, BoxStats::of(v)?)))
                .collect();
            let ends = boxes.iter().flat_map(|(_, b)| {
                b.outliers
                    .iter()
                    .copied()
                    .chain([b.whisker_low, b.whisker_high])
            });
            let Some(y_extent) = extent(ends) else {
                return no_data(root, title);
            };
            let x = GroupAxis(groups.len());
            let mut chart = builder(root, title, TITLE_SIZE)
                .build_cartesian_2d(x, with_headroom(y_extent, 0.06, 0.4))?;
            let name = |v: &f64| {
                let i = v.round();
                let named = (v - i).abs() < 1e-6 && i >= 0.0;
                named
                    .then(|| groups.get(i as usize))
                    .flatten()
                    .map(|g| g.0.clone())
                    .unwrap_or_default()
            };
            paper_mesh(&mut chart.configure_mesh(), "", y_label)
                .disable_x_mesh()
                .x_label_formatter(&name)
                .draw()?;
            let (blue, orange, green) = (colour(0), colour(1), colour(2));
            let half = 0.22;
            chart
                .draw_series(boxes.iter().map(|(k, b)| {
                    Rectangle::new([(k - half, b.q1), (k + half, b.q3)], blue.mix(0.2).filled())
                }))?
                .label("Q1–Q3")
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 7), (x + 22, y + 7)], blue.mix(0.4).filled())
                });
            chart.draw_series(boxes.iter().map(|(k, b)| {
                Rectangle::new([(k - half, b.q1), (k + half, b.q3)], blue.stroke_width(2))
            }))?;
            let whisker = BLACK.stroke_width(2);
            chart
                .draw_series(boxes.iter().flat_map(|(k, b)| {
                    let cap = half / 2.0;
                    [
                        vec![(*k, b.q1), (*k, b.whisker_low)],
                        vec![(*k, b.q3), (*k, b.whisker_high)],
                        vec![(k - cap, b.whisker_low), (k + cap, b.whisker_low)],
                        vec![(k - cap, b.whisker_high), (k + cap, b.whisker_high)],
                    ]
                    .map(|p| PathElement::new(p, whisker))
                }))?
                .label("whiskers (1.5 IQR)")
                .legend(move |c| swatch_line(c, whisker));
            let median_style = orange.stroke_width(3);
            chart
                .draw_series(boxes.iter().map(|(k, b)| {
                    PathElement::new(
                        vec![(k - half, b.median), (k + half, b.median)],
                        median_style,
                    )
                }))?
                .label("median")
                .legend(move |c| swatch_line(c, median_style));
            chart
                .draw_series(
                    boxes
                        .iter()
                        .map(|(k, b)| TriangleMarker::new((*k, b.mean), 7, green.filled())),
                )?
                .label("mean")
                .legend(move |(x, y)| TriangleMarker::new((x + 11, y), 7, green.filled()));
            if boxes.iter().any(|(_, b)| !b.outliers.is_empty()) {
                let red = colour(3).stroke_width(2);
                chart
                    .draw_series(boxes.iter().flat_map(|(k, b)| {
                        b.outliers.iter().map(move |&o| Cross::new((*k, o), 6, red))
                    }))?
                    .label("outliers")
                    .legend(move |(x, y)| Cross::new((x + 11, y), 6, red));
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)
        })
    }

    /// Lines with point markers, one colour and marker shape per series.
    pub fn lines(
        &self,
        file_name: &str,
        title: &str,
        x_label: &str,
        y_label: &str,
        series: &[Series],
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, FIGURE, |root| {
            let finite = |s: &Series| -> Vec<(f64, f64)> {
                s.points
                    .iter()
                    .copied()
                    .filter(|p| p.0.is_finite() && p.1.is_finite())
                    .collect()
            };
            let series: Vec<(&str, Vec<(f64, f64)>)> = series
                .iter()
                .map(|s| (s.label.as_str(), finite(s)))
                .collect();
            let all = || series.iter().flat_map(|s| s.1.iter().copied());
            let (Some(xe), Some(ye)) = (extent(all().map(|p| p.0)), extent(all().map(|p| p.1)))
            else {
                return no_data(root, title);
            };
            let mut chart = builder(root, title, TITLE_SIZE)
                .build_cartesian_2d(padded(xe, 0.04), with_headroom(ye, 0.06, 0.15))?;
            paper_mesh(&mut chart.configure_mesh(), x_label, y_label).draw()?;
            for (i, (label, points)) in series.iter().enumerate().filter(|s| !s.1 .1.is_empty()) {
                let c = colour(i);
                chart.draw_series(LineSeries::new(points.iter().copied(), c.stroke_width(2)))?;
                draw_markers(
                    &mut chart,
                    i,
                    points,
                    5,
                    c,
                    Some(label),
                    Some(c.stroke_width(2)),
                )?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperLeft)
        })
    }

    /// A parameter sweep: the mean against the parameter, a line with
    /// markers and error bars of ± one standard deviation. `points` are
    /// `(x, mean, std)`; a non-finite std draws no bar.
    pub fn sweep(
        &self,
        file_name: &str,
        title: &str,
        x_label: &str,
        y_label: &str,
        points: &[(f64, f64, f64)],
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, FIGURE, |root| {
            let mut pts: Vec<(f64, f64, f64)> = points
                .iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .map(|&(x, m, s)| (x, m, if s.is_finite() { s.abs() } else { 0.0 }))
                .collect();
            pts.sort_by(|a, b| a.0.total_cmp(&b.0));
            let ys = pts.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]);
            let (Some(xe), Some(ye)) = (extent(pts.iter().map(|p| p.0)), extent(ys)) else {
                return no_data(root, title);
            };
            let mut chart = builder(root, title, TITLE_SIZE)
                .build_cartesian_2d(padded(xe, 0.06), with_headroom(ye, 0.06, 0.15))?;
            paper_mesh(&mut chart.configure_mesh(), x_label, y_label).draw()?;
            let c = colour(0);
            chart.draw_series(LineSeries::new(
                pts.iter().map(|p| (p.0, p.1)),
                c.stroke_width(2),
            ))?;
            chart
                .draw_series(pts.iter().map(|&(x, m, s)| {
                    ErrorBar::new_vertical(x, m - s, m, m + s, c.stroke_width(2), 14)
                }))?
                .label("mean ± std")
                .legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new(vec![(0, 0), (22, 0)], c.stroke_width(2))
                        + PathElement::new(vec![(11, -7), (11, 7)], c.stroke_width(2))
                });
            chart.draw_series(
                pts.iter()
                    .map(|&(x, m, _)| Circle::new((x, m), 5, c.filled())),
            )?;
            legend(&mut chart, SeriesLabelPosition::UpperRight)
        })
    }
}
