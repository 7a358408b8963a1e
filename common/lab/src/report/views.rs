//! Figures of positions in space (mm): the three views of a workspace and
//! the top view of reached targets.

use std::path::PathBuf;

use plotters::chart::SeriesLabelPosition;
use plotters::prelude::*;

use super::style::*;
use super::{Report, ReportError};

/// The panels of [`Report::scatter_views`]: axis indices and caption.
const VIEWS: [(usize, usize, &str); 3] = [
    (0, 1, "top view (x–y)"),
    (0, 2, "front view (x–z)"),
    (1, 2, "side view (y–z)"),
];
const AXIS: [&str; 3] = ["x (mm)", "y (mm)", "z (mm)"];

fn finite(p: &[f64; 3]) -> bool {
    p.iter().all(|v| v.is_finite())
}

impl Report {
    /// Three panels side by side (top x–y, front x–z, side y–z) on one
    /// scale, a colour per group, and the bounding box of all the points as
    /// a dashed rectangle in each panel (its size in the legend).
    pub fn scatter_views(
        &self,
        file_name: &str,
        title: &str,
        groups: &[(String, Vec<[f64; 3]>)],
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, WIDE_FIGURE, |root| {
            let groups: Vec<(&str, Vec<[f64; 3]>)> = groups
                .iter()
                .map(|(n, p)| (n.as_str(), p.iter().copied().filter(finite).collect()))
                .collect();
            let all = || groups.iter().flat_map(|g| g.1.iter());
            let Some(bounds) = [0, 1, 2]
                .map(|k| extent(all().map(|p| p[k])))
                .into_iter()
                .collect::<Option<Vec<(f64, f64)>>>()
            else {
                return no_data(root, title);
            };
            // one scale for every axis: the widest extent, padded
            let span = bounds
                .iter()
                .map(|b| padded(*b, 0.08))
                .map(|r| r.end - r.start);
            let half = span.fold(0.0, f64::max) / 2.0;
            let range = |k: usize| {
                let c = (bounds[k].0 + bounds[k].1) / 2.0;
                (c - half)..(c + half)
            };
            let body = titled(root, title)?;
            let many = all().count() > 2000;
            for (panel, &(a, b, caption)) in body.split_evenly((1, 3)).iter().zip(&VIEWS) {
                let mut chart =
                    builder(panel, caption, CAPTION_SIZE).build_cartesian_2d(range(a), range(b))?;
                paper_mesh(&mut chart.configure_mesh(), AXIS[a], AXIS[b]).draw()?;
                for (i, (name, points)) in groups.iter().enumerate() {
                    let c = colour(i);
                    let (size, fill) = if many {
                        (2, c.mix(0.5))
                    } else {
                        (3, c.mix(0.8))
                    };
                    chart
                        .draw_series(
                            points
                                .iter()
                                .map(|p| Circle::new((p[a], p[b]), size, fill.filled())),
                        )?
                        .label(format!("{name} (n = {})", points.len()))
                        .legend(move |(x, y)| Circle::new((x + 11, y), 5, c.filled()));
                }
                let ((a0, a1), (b0, b1)) = (bounds[a], bounds[b]);
                let corners = [(a0, b0), (a1, b0), (a1, b1), (a0, b1), (a0, b0)];
                let style = BLACK.stroke_width(2);
                chart
                    .draw_series(DashedLineSeries::new(corners, 10, 6, style))?
                    .label(format!("bounds {} × {} mm", short(a1 - a0), short(b1 - b0)))
                    .legend(move |c| swatch_line(c, style));
                legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
            }
            Ok(())
        })
    }

    /// Top view (x–y, mm) of an inverse-kinematics experiment: the targets
    /// as open circles, each reached set as markers of its own colour and
    /// shape, and a thin line from target `i` to reached point `i`.
    pub fn targets_reached(
        &self,
        file_name: &str,
        title: &str,
        targets: &[[f64; 3]],
        reached: &[(String, Vec<[f64; 3]>)],
    ) -> Result<PathBuf, ReportError> {
        self.render(file_name, FIGURE, |root| {
            let ok = |p: &&[f64; 3]| p[0].is_finite() && p[1].is_finite();
            let every = || {
                targets
                    .iter()
                    .chain(reached.iter().flat_map(|r| r.1.iter()))
                    .filter(ok)
            };
            let (Some(xe), Some(ye)) =
                (extent(every().map(|p| p[0])), extent(every().map(|p| p[1])))
            else {
                return no_data(root, title);
            };
            // plot area of a FIGURE with the builder's label areas and margins
            let aspect = (FIGURE.0 as f64 - 88.0 - 36.0) / (FIGURE.1 as f64 - 62.0 - 36.0 - 45.0);
            let (x, y) = equal_ranges(xe, ye, aspect);
            let mut chart = builder(root, title, TITLE_SIZE).build_cartesian_2d(x, y)?;
            paper_mesh(&mut chart.configure_mesh(), AXIS[0], AXIS[1]).draw()?;
            for (i, (_, points)) in reached.iter().enumerate() {
                let thin = colour(i).mix(0.6).stroke_width(1);
                chart.draw_series(
                    targets
                        .iter()
                        .zip(points)
                        .filter(|(t, p)| ok(t) && ok(p))
                        .map(|(t, p)| PathElement::new(vec![(t[0], t[1]), (p[0], p[1])], thin)),
                )?;
            }
            let ring = BLACK.stroke_width(2);
            chart
                .draw_series(
                    targets
                        .iter()
                        .filter(ok)
                        .map(|t| Circle::new((t[0], t[1]), 8, ring)),
                )?
                .label(format!(
                    "targets (n = {})",
                    targets.iter().filter(ok).count()
                ))
                .legend(move |(x, y)| Circle::new((x + 11, y), 7, ring));
            for (i, (name, points)) in reached.iter().enumerate() {
                let points: Vec<(f64, f64)> =
                    points.iter().filter(ok).map(|p| (p[0], p[1])).collect();
                draw_markers(&mut chart, i, &points, 4, colour(i), Some(name), None)?;
            }
            legend(&mut chart, SeriesLabelPosition::UpperRight)
        })
    }
}
