//! What shows of a disc behind others: the area and the centroid of a
//! disc less the discs drawn over it, in closed form (a disc less the lens
//! each nearer disc cuts from it, plus what two nearer discs cut twice).
//! The beacon's model fit ([`crate::model_fit`]) predicts from these what
//! each camera sees of a sphere that a nearer one partly hides.

/// A disc in the image: centre and radius, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disc {
    pub c: [f64; 2],
    pub r: f64,
}

/// Area and centroid of a region.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    pub area: f64,
    pub centroid: [f64; 2],
}

/// Area and first moments (area times centroid) of a region, to add up.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    area: f64,
    mx: f64,
    my: f64,
}

impl Sums {
    fn of(area: f64, c: [f64; 2]) -> Sums {
        Sums {
            area,
            mx: area * c[0],
            my: area * c[1],
        }
    }

    fn minus(self, o: Sums) -> Sums {
        Sums {
            area: self.area - o.area,
            mx: self.mx - o.mx,
            my: self.my - o.my,
        }
    }

    fn plus(self, o: Sums) -> Sums {
        Sums {
            area: self.area + o.area,
            mx: self.mx + o.mx,
            my: self.my + o.my,
        }
    }
}

/// Points of the grid that measures where three discs overlap, per side.
const TRIPLE_GRID: usize = 24;

/// The part of `disc` that `nearer` (drawn over it) leave in view. Its
/// area is 0 (and its centroid the disc's centre) when they hide it all.
pub fn visible(disc: Disc, nearer: &[Disc]) -> Moments {
    let mut s = Sums::of(std::f64::consts::PI * disc.r * disc.r, disc.c);
    for (i, a) in nearer.iter().enumerate() {
        s = s.minus(lens(disc, *a));
        for b in &nearer[i + 1..] {
            s = s.plus(triple(disc, *a, *b));
        }
    }
    if s.area <= 1e-9 {
        return Moments {
            area: 0.0,
            centroid: disc.c,
        };
    }
    Moments {
        area: s.area,
        centroid: [s.mx / s.area, s.my / s.area],
    }
}

/// The lens where two discs overlap.
fn lens(p: Disc, q: Disc) -> Sums {
    let (dx, dy) = (q.c[0] - p.c[0], q.c[1] - p.c[1]);
    let d = dx.hypot(dy);
    if d >= p.r + q.r {
        return Sums::default();
    }
    if d <= (p.r - q.r).abs() {
        let small = if p.r <= q.r { p } else { q };
        return Sums::of(std::f64::consts::PI * small.r * small.r, small.c);
    }
    // The chord is `a` from p's centre along the line of centres, `d - a`
    // from q's; the lens is p's segment beyond it and q's segment before it.
    let a = (d * d + p.r * p.r - q.r * q.r) / (2.0 * d);
    let (area_p, from_p) = segment(p.r, a);
    let (area_q, from_q) = segment(q.r, d - a);
    let area = area_p + area_q;
    if area <= 0.0 {
        return Sums::default();
    }
    let along = (area_p * from_p + area_q * (d - from_q)) / area;
    let (ux, uy) = (dx / d, dy / d);
    Sums::of(area, [p.c[0] + along * ux, p.c[1] + along * uy])
}

/// The segment of a disc of radius `r` beyond a chord `h` from its centre
/// (`h` may be negative: more than half the disc): its area and the
/// distance of its centroid from the centre, toward the chord.
fn segment(r: f64, h: f64) -> (f64, f64) {
    let h = h.clamp(-r, r);
    let half = (r * r - h * h).max(0.0).sqrt();
    let area = r * r * (h / r).acos() - h * half;
    if area <= 1e-12 {
        return (0.0, r);
    }
    (area, 2.0 * half.powi(3) / (3.0 * area))
}

/// Where three discs overlap, measured on a grid over the lens of the first
/// two (small: it is what two nearer spheres both cut from a third).
fn triple(p: Disc, a: Disc, b: Disc) -> Sums {
    if lens(p, a).area <= 0.0 || lens(p, b).area <= 0.0 || lens(a, b).area <= 0.0 {
        return Sums::default();
    }
    let inside =
        |d: &Disc, x: f64, y: f64| (x - d.c[0]).powi(2) + (y - d.c[1]).powi(2) <= d.r * d.r;
    let x0 = (p.c[0] - p.r).max(a.c[0] - a.r).max(b.c[0] - b.r);
    let x1 = (p.c[0] + p.r).min(a.c[0] + a.r).min(b.c[0] + b.r);
    let y0 = (p.c[1] - p.r).max(a.c[1] - a.r).max(b.c[1] - b.r);
    let y1 = (p.c[1] + p.r).min(a.c[1] + a.r).min(b.c[1] + b.r);
    if x1 <= x0 || y1 <= y0 {
        return Sums::default();
    }
    let (sx, sy) = (
        (x1 - x0) / TRIPLE_GRID as f64,
        (y1 - y0) / TRIPLE_GRID as f64,
    );
    let mut s = Sums::default();
    for i in 0..TRIPLE_GRID {
        let x = x0 + (i as f64 + 0.5) * sx;
        for j in 0..TRIPLE_GRID {
            let y = y0 + (j as f64 + 0.5) * sy;
            if inside(&p, x, y) && inside(&a, x, y) && inside(&b, x, y) {
                s = s.plus(Sums::of(sx * sy, [x, y]));
            }
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The same moments counted on a fine grid.
    fn counted(disc: Disc, nearer: &[Disc]) -> Moments {
        let n = 1200;
        let step = 2.0 * disc.r / n as f64;
        let mut s = Sums::default();
        for i in 0..n {
            let x = disc.c[0] - disc.r + (i as f64 + 0.5) * step;
            for j in 0..n {
                let y = disc.c[1] - disc.r + (j as f64 + 0.5) * step;
                let within = |d: &Disc| (x - d.c[0]).powi(2) + (y - d.c[1]).powi(2) <= d.r * d.r;
                if within(&disc) && !nearer.iter().any(within) {
                    s = s.plus(Sums::of(step * step, [x, y]));
                }
            }
        }
        Moments {
            area: s.area,
            centroid: [s.mx / s.area.max(1e-12), s.my / s.area.max(1e-12)],
        }
    }

    fn close(a: Moments, b: Moments, area_tol: f64, px: f64) {
        assert!(
            (a.area - b.area).abs() <= area_tol * b.area.max(1.0),
            "{a:?} vs {b:?}"
        );
        let off = (a.centroid[0] - b.centroid[0]).hypot(a.centroid[1] - b.centroid[1]);
        assert!(off <= px, "{a:?} vs {b:?}: {off} px");
    }

    #[test]
    fn a_free_disc_shows_whole_and_a_covered_one_not_at_all() {
        let d = Disc {
            c: [10.0, 20.0],
            r: 5.0,
        };
        let m = visible(
            d,
            &[Disc {
                c: [30.0, 20.0],
                r: 5.0,
            }],
        );
        assert!((m.area - std::f64::consts::PI * 25.0).abs() < 1e-9);
        assert_eq!(m.centroid, [10.0, 20.0]);
        let hidden = visible(
            d,
            &[Disc {
                c: [11.0, 20.0],
                r: 7.0,
            }],
        );
        assert_eq!(hidden.area, 0.0);
    }

    #[test]
    fn a_crescent_matches_its_pixels_counted() {
        // Behind a larger disc (a nearer sphere), mostly hidden, and the
        // chord past either centre.
        let d = Disc {
            c: [0.0, 0.0],
            r: 20.0,
        };
        for (c, r) in [
            ([12.0, 5.0], 21.0),
            ([30.0, -8.0], 22.0),
            ([-6.0, 3.0], 21.5),
        ] {
            let front = Disc { c, r };
            close(visible(d, &[front]), counted(d, &[front]), 1e-3, 0.02);
        }
    }

    #[test]
    fn two_discs_in_front_are_counted_once_where_they_overlap() {
        let d = Disc {
            c: [0.0, 0.0],
            r: 20.0,
        };
        let a = Disc {
            c: [18.0, 6.0],
            r: 21.0,
        };
        let b = Disc {
            c: [10.0, -16.0],
            r: 20.5,
        };
        close(visible(d, &[a, b]), counted(d, &[a, b]), 5e-3, 0.1);
    }
}
