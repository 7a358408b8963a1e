//! Shapes the arm can draw, as a path: a square, an equilateral triangle or a
//! circle lying in a horizontal plane (the paper's authors drew a square and
//! a triangle). A [`Shape`] gives the points a path visits
//! ([`Shape::targets`]) and how far a reached point is from the outline it
//! should have drawn ([`Shape::outline_distance_mm`]).
//!
//! Conventions (rig frame, mm; the arm hangs down from its base at z = 0):
//! - the shape lies in the plane z = `center_mm[2]`;
//! - "counter-clockwise" is seen from above (looking down -z): from +x
//!   towards +y;
//! - square: sides parallel to x and y, side `size_mm`; corners, in order,
//!   at (+h, -h), (+h, +h), (-h, +h), (-h, -h) from the centre, h = side / 2;
//! - triangle: equilateral, side `size_mm`, centred on its centroid, one
//!   corner towards +x; corners at 0°, 120° and 240° about the centre, at
//!   the circumradius side / √3;
//! - circle: diameter `size_mm`, starting at +x of the centre.
//!
//! The targets are spaced evenly by arc length along the closed outline,
//! starting at the first corner (the circle: at +x), counter-clockwise, the
//! start not repeated at the end. A square of 20 points has one on each
//! corner; a triangle of 20 points has its first corner only (20 is not a
//! multiple of 3).

use serde::{Deserialize, Serialize};

/// Points of a shape when `points` is not given.
pub const DEFAULT_POINTS: usize = 20;
/// Fewest points a shape may have.
pub const MIN_POINTS: usize = 3;
/// Most points a shape may have (a path's limit).
pub const MAX_POINTS: usize = 1000;

/// Which shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "runtime", derive(clap::ValueEnum))] // a command-line value too
pub enum ShapeKind {
    /// Sides parallel to x and y.
    Square,
    /// Equilateral, one corner towards +x of its centroid.
    Triangle,
    Circle,
}

/// A shape in the horizontal plane through its centre, as a path's targets.
/// JSON: `{"kind": "square", "size_mm": 60, "center_mm": [0, 0, -380],
/// "points": 20}` (`points` may be left out).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shape {
    pub kind: ShapeKind,
    /// Square and triangle: the side length, mm; circle: the diameter, mm.
    pub size_mm: f64,
    /// The centre (the triangle's centroid), rig frame, mm; the shape lies
    /// in the horizontal plane z = `center_mm[2]`.
    pub center_mm: [f64; 3],
    /// How many targets along the outline ([`DEFAULT_POINTS`] when left
    /// out), [`MIN_POINTS`] to [`MAX_POINTS`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
}

/// What is wrong with a shape; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ShapeError {
    #[error("field `size_mm`: expected a finite size above 0 mm, got {0}")]
    Size(f64),
    #[error("field `points`: expected {MIN_POINTS} to {MAX_POINTS} points, got {0}")]
    Points(usize),
    #[error("field `center_mm`: expected three finite numbers, got {0:?}")]
    Center([f64; 3]),
}

impl ShapeError {
    /// The field the error is about (`size_mm`, `points`, `center_mm`).
    pub fn field(&self) -> &'static str {
        match self {
            ShapeError::Size(_) => "size_mm",
            ShapeError::Points(_) => "points",
            ShapeError::Center(_) => "center_mm",
        }
    }
}

impl Shape {
    /// Whether the shape can be drawn: a finite size above 0, a finite
    /// centre, [`MIN_POINTS`] to [`MAX_POINTS`] points.
    pub fn validate(&self) -> Result<(), ShapeError> {
        if !(self.size_mm.is_finite() && self.size_mm > 0.0) {
            return Err(ShapeError::Size(self.size_mm));
        }
        if !self.center_mm.iter().all(|v| v.is_finite()) {
            return Err(ShapeError::Center(self.center_mm));
        }
        let n = self.point_count();
        if !(MIN_POINTS..=MAX_POINTS).contains(&n) {
            return Err(ShapeError::Points(n));
        }
        Ok(())
    }

    /// How many targets: `points`, or [`DEFAULT_POINTS`].
    pub fn point_count(&self) -> usize {
        self.points.unwrap_or(DEFAULT_POINTS)
    }

    /// The polygon's corners in order (counter-clockwise from the first);
    /// none for a circle.
    pub fn corners(&self) -> Vec<[f64; 3]> {
        let [cx, cy, cz] = self.center_mm;
        match self.kind {
            ShapeKind::Square => {
                let h = self.size_mm / 2.0;
                [(h, -h), (h, h), (-h, h), (-h, -h)]
                    .into_iter()
                    .map(|(dx, dy)| [cx + dx, cy + dy, cz])
                    .collect()
            }
            ShapeKind::Triangle => {
                let r = self.size_mm / 3f64.sqrt();
                (0..3)
                    .map(|i| {
                        let a = f64::from(i) * std::f64::consts::TAU / 3.0;
                        [cx + r * a.cos(), cy + r * a.sin(), cz]
                    })
                    .collect()
            }
            ShapeKind::Circle => Vec::new(),
        }
    }

    /// Length of the closed outline, mm.
    pub fn perimeter_mm(&self) -> f64 {
        match self.kind {
            ShapeKind::Square => 4.0 * self.size_mm,
            ShapeKind::Triangle => 3.0 * self.size_mm,
            ShapeKind::Circle => std::f64::consts::PI * self.size_mm,
        }
    }

    /// The point at arc length `s` (mm) along the outline from its start,
    /// counter-clockwise (taken modulo the perimeter).
    pub fn point_at_mm(&self, s: f64) -> [f64; 3] {
        let [cx, cy, cz] = self.center_mm;
        let perimeter = self.perimeter_mm();
        let s = s.rem_euclid(perimeter);
        match self.kind {
            ShapeKind::Circle => {
                let r = self.size_mm / 2.0;
                let a = s / r;
                [cx + r * a.cos(), cy + r * a.sin(), cz]
            }
            ShapeKind::Square | ShapeKind::Triangle => {
                let corners = self.corners();
                let side = self.size_mm;
                let edges = corners.len();
                let i = ((s / side).floor() as usize).min(edges - 1);
                let t = ((s - i as f64 * side) / side).clamp(0.0, 1.0);
                let (a, b) = (corners[i], corners[(i + 1) % edges]);
                [
                    a[0] + t * (b[0] - a[0]),
                    a[1] + t * (b[1] - a[1]),
                    a[2] + t * (b[2] - a[2]),
                ]
            }
        }
    }

    /// The path's targets: [`point_count`](Self::point_count) points evenly
    /// spaced by arc length along the closed outline, from the first corner
    /// (the circle: +x of the centre), counter-clockwise seen from above,
    /// the start not repeated at the end. Call [`validate`](Self::validate)
    /// first: an invalid shape's targets are meaningless.
    pub fn targets(&self) -> Vec<[f64; 3]> {
        let n = self.point_count();
        let step = self.perimeter_mm() / n as f64;
        (0..n).map(|k| self.point_at_mm(k as f64 * step)).collect()
    }

    /// Distance (3-D, mm) from `p` to the nearest point of the outline: the
    /// polygon's edges, or the circle.
    pub fn outline_distance_mm(&self, p: [f64; 3]) -> f64 {
        let [cx, cy, cz] = self.center_mm;
        match self.kind {
            ShapeKind::Circle => {
                let r = (p[0] - cx).hypot(p[1] - cy);
                (r - self.size_mm / 2.0).hypot(p[2] - cz)
            }
            ShapeKind::Square | ShapeKind::Triangle => {
                let corners = self.corners();
                (0..corners.len())
                    .map(|i| segment_distance(p, corners[i], corners[(i + 1) % corners.len()]))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

/// Distance from `p` to the segment from `a` to `b`.
fn segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> f64 {
    let ab = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let ap = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
    let t = if len2 > 0.0 {
        ((ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let d = [ap[0] - t * ab[0], ap[1] - t * ab[1], ap[2] - t * ab[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::TAU;

    const KINDS: [ShapeKind; 3] = [ShapeKind::Square, ShapeKind::Triangle, ShapeKind::Circle];

    fn shape(kind: ShapeKind, points: Option<usize>) -> Shape {
        Shape {
            kind,
            size_mm: 60.0,
            center_mm: [10.0, -20.0, -380.0],
            points,
        }
    }

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        crate::geometry::distance_mm(a, b)
    }

    /// Where `p` (on the outline) lies along it from the start, mm.
    fn arc_position(s: &Shape, p: [f64; 3]) -> f64 {
        if s.kind == ShapeKind::Circle {
            let a = (p[1] - s.center_mm[1]).atan2(p[0] - s.center_mm[0]);
            return a.rem_euclid(TAU) * s.size_mm / 2.0;
        }
        let c = s.corners();
        let i = (0..c.len())
            .find(|&i| segment_distance(p, c[i], c[(i + 1) % c.len()]) < 1e-9)
            .expect("the point is on an edge");
        i as f64 * s.size_mm + dist(c[i], p)
    }

    #[test]
    fn targets_are_evenly_spaced_along_the_perimeter() {
        for kind in KINDS {
            for n in [3, 7, 20, 64] {
                let s = shape(kind, Some(n));
                let t = s.targets();
                assert_eq!(t.len(), n, "{kind:?}");
                let step = s.perimeter_mm() / n as f64;
                let arcs: Vec<f64> = t.iter().map(|&p| arc_position(&s, p)).collect();
                for k in 0..n {
                    let gap = (arcs[(k + 1) % n] - arcs[k]).rem_euclid(s.perimeter_mm());
                    assert!(
                        (gap - step).abs() < 1e-9,
                        "{kind:?} n={n}: gap {k} is {gap}, not {step}"
                    );
                }
            }
        }
        // A 20-point square's neighbours are all 12 mm apart (4 per side).
        let sq = shape(ShapeKind::Square, None).targets();
        for k in 0..20 {
            assert!((dist(sq[k], sq[(k + 1) % 20]) - 12.0).abs() < 1e-9, "{k}");
        }
        assert_eq!(sq[5], [40.0, 10.0, -380.0], "the second corner");
    }

    #[test]
    fn every_target_lies_on_the_outline_in_the_centre_plane() {
        for kind in KINDS {
            let s = shape(kind, None);
            for p in s.targets() {
                assert!(s.outline_distance_mm(p) < 1e-9, "{kind:?} {p:?}");
                assert_eq!(p[2], -380.0);
            }
        }
    }

    #[test]
    fn a_point_off_the_outline_by_d_in_z_is_d_from_it() {
        for kind in KINDS {
            let s = shape(kind, Some(37));
            for (i, p) in s.targets().into_iter().enumerate() {
                let d = 0.5 + i as f64;
                for dz in [d, -d] {
                    let q = [p[0], p[1], p[2] + dz];
                    let got = s.outline_distance_mm(q);
                    assert!((got - d).abs() < 1e-9, "{kind:?} {q:?}: {got}");
                }
            }
        }
        // The centre, 5 mm up: the inradius (the circle's radius) and 5 mm.
        let up = |s: &Shape| [s.center_mm[0], s.center_mm[1], s.center_mm[2] + 5.0];
        for (kind, inradius) in [
            (ShapeKind::Square, 30.0),
            (ShapeKind::Triangle, 60.0 / (2.0 * 3f64.sqrt())),
            (ShapeKind::Circle, 30.0),
        ] {
            let s = shape(kind, None);
            let want = inradius.hypot(5.0);
            let got = s.outline_distance_mm(up(&s));
            assert!((got - want).abs() < 1e-9, "{kind:?}: {got} != {want}");
        }
        // Outside a square's corner: the distance to the corner.
        let s = shape(ShapeKind::Square, None);
        let got = s.outline_distance_mm([43.0, 14.0, -380.0]);
        assert!((got - 5.0).abs() < 1e-9, "{got}");
    }

    #[test]
    fn targets_go_counter_clockwise_from_the_first_corner() {
        let [cx, cy, cz] = shape(ShapeKind::Square, None).center_mm;
        let r = 60.0 / 3f64.sqrt();
        for (kind, start) in [
            (ShapeKind::Square, [cx + 30.0, cy - 30.0, cz]),
            (ShapeKind::Triangle, [cx + r, cy, cz]),
            (ShapeKind::Circle, [cx + 30.0, cy, cz]),
        ] {
            let s = shape(kind, None);
            let t = s.targets();
            assert!(dist(t[0], start) < 1e-9, "{kind:?} starts at {:?}", t[0]);
            assert!(dist(*t.last().unwrap(), start) > 1.0, "start not repeated");
            // The angle about the centre only grows, once round.
            let angle = |p: [f64; 3]| (p[1] - cy).atan2(p[0] - cx);
            let mut turned = 0.0;
            for k in 0..t.len() {
                let step = (angle(t[(k + 1) % t.len()]) - angle(t[k])).rem_euclid(TAU);
                assert!(step > 0.0 && step < TAU / 2.0, "{kind:?} step {k}: {step}");
                turned += step;
            }
            assert!((turned - TAU).abs() < 1e-9, "{kind:?} turns {turned}");
            // And the signed area (shoelace) is positive.
            let area: f64 = (0..t.len())
                .map(|k| {
                    let (a, b) = (t[k], t[(k + 1) % t.len()]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum();
            assert!(area > 0.0, "{kind:?}");
        }
    }

    #[test]
    fn validate_names_the_field() {
        let ok = shape(ShapeKind::Triangle, None);
        assert_eq!(ok.validate(), Ok(()));
        assert_eq!(ok.point_count(), DEFAULT_POINTS);
        for n in [MIN_POINTS, MAX_POINTS] {
            assert_eq!(shape(ShapeKind::Circle, Some(n)).validate(), Ok(()));
        }
        let field = |s: Shape| {
            let e = s.validate().unwrap_err();
            let text = e.to_string();
            assert!(text.contains(&format!("`{}`", e.field())), "{text}");
            e.field()
        };
        for size in [0.0, -60.0, f64::NAN, f64::INFINITY] {
            let mut s = ok.clone();
            s.size_mm = size;
            assert_eq!(field(s), "size_mm", "{size}");
        }
        for n in [0, 2, MAX_POINTS + 1] {
            assert_eq!(field(shape(ShapeKind::Square, Some(n))), "points", "{n}");
        }
        let mut s = ok.clone();
        s.center_mm[1] = f64::NAN;
        assert_eq!(field(s), "center_mm");
    }

    #[test]
    fn json_names_and_default_points() {
        let s: Shape = serde_json::from_str(
            r#"{"kind": "triangle", "size_mm": 60, "center_mm": [0, 0, -380]}"#,
        )
        .unwrap();
        assert_eq!(s.kind, ShapeKind::Triangle);
        assert_eq!(s.points, None);
        assert_eq!(s.targets().len(), 20);
        let c = shape(ShapeKind::Circle, Some(12));
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains(r#""kind":"circle""#), "{text}");
        assert_eq!(serde_json::from_str::<Shape>(&text).unwrap(), c);
        assert!(serde_json::from_str::<Shape>(
            r#"{"kind": "hexagon", "size_mm": 1, "center_mm": [0, 0, 0]}"#
        )
        .is_err());
    }

    /// The shipped shape paths (deploy/paths/), read as `paulctl path` reads them.
    fn read_path_file(name: &str) -> Vec<[f64; 3]> {
        let path = format!("{}/../deploy/paths/{name}", env!("CARGO_MANIFEST_DIR"));
        crate::path_file::read(std::path::Path::new(&path))
            .unwrap_or_else(|e| panic!("{e}"))
            .into_iter()
            .map(|t| {
                assert_eq!(t.euler_zyx_deg, None, "{name}: positions only");
                t.position_mm
            })
            .collect()
    }

    /// What deploy/paths/{square,triangle,circle}.csv draw: 60 mm shapes of
    /// 20 points about the arm's axis 5 mm above its rest position (every
    /// target reachable by the shipped dataset's model).
    const SHIPPED_CENTER_MM: [f64; 3] = [0.0, 0.0, -385.0];

    #[test]
    fn the_shipped_shape_paths_are_the_shapes_targets() {
        for (kind, name) in [
            (ShapeKind::Square, "square.csv"),
            (ShapeKind::Triangle, "triangle.csv"),
            (ShapeKind::Circle, "circle.csv"),
        ] {
            let s = Shape {
                kind,
                size_mm: 60.0,
                center_mm: SHIPPED_CENTER_MM,
                points: Some(20),
            };
            let want = s.targets();
            let got = read_path_file(name);
            assert_eq!(got.len(), want.len(), "{name}");
            for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                assert!(
                    dist(*g, *w) <= 0.01,
                    "{name} row {i}: {g:?}, expected {w:?}"
                );
            }
        }
    }
}
