//! A circle through edge points: an algebraic (Kåsa) fit, refined by
//! Gauss–Newton on the points' geometric distances, and how much of the
//! circle the points cover. Used for a sphere whose image another sphere
//! overlaps: its centre from the free part of its outline.

// 3×3 normal equations read best with their indices.
#![allow(clippy::needless_range_loop)]

/// A fitted circle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub u: f64,
    pub v: f64,
    pub r: f64,
    /// RMS distance of the points from the circle, pixels.
    pub rms: f64,
    /// Angle the points span around the centre (2π less the widest gap),
    /// radians.
    pub coverage: f64,
    /// Standard error of the centre, pixels (from the fit's normal matrix
    /// and its residuals, these taken as at least 0.1 px).
    pub centre_sigma: f64,
}

/// Solves the 3×3 system `a x = b` (Gaussian elimination, partial pivoting).
fn solve3(mut a: [[f64; 3]; 3], mut b: [f64; 3]) -> Option<[f64; 3]> {
    for col in 0..3 {
        let piv = (col..3).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[piv][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, piv);
        b.swap(col, piv);
        for row in col + 1..3 {
            let f = a[row][col] / a[col][col];
            for k in col..3 {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 3];
    for row in (0..3).rev() {
        let s: f64 = (row + 1..3).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// The circle through `pts` (at least 5 of them), or `None` when they do
/// not determine one.
pub fn fit(pts: &[[f64; 2]]) -> Option<Circle> {
    if pts.len() < 5 {
        return None;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p[0]).sum::<f64>() / n,
        pts.iter().map(|p| p[1]).sum::<f64>() / n,
    );
    // Kåsa: x² + y² + D x + E y + F = 0 in least squares, centred coordinates.
    let (mut a, mut b) = ([[0.0; 3]; 3], [0.0; 3]);
    for p in pts {
        let (x, y) = (p[0] - mx, p[1] - my);
        let row = [x, y, 1.0];
        let z = -(x * x + y * y);
        for i in 0..3 {
            for j in 0..3 {
                a[i][j] += row[i] * row[j];
            }
            b[i] += row[i] * z;
        }
    }
    let [d, e, f] = solve3(a, b)?;
    let (mut cx, mut cy) = (-d / 2.0, -e / 2.0);
    let r2 = cx * cx + cy * cy - f;
    if r2 <= 0.0 {
        return None;
    }
    let mut r = r2.sqrt();
    // Gauss–Newton on the geometric distances.
    for _ in 0..10 {
        let (mut a, mut b) = ([[0.0; 3]; 3], [0.0; 3]);
        for p in pts {
            let (dx, dy) = (p[0] - mx - cx, p[1] - my - cy);
            let dist = dx.hypot(dy).max(1e-9);
            let res = dist - r;
            let jac = [-dx / dist, -dy / dist, -1.0];
            for i in 0..3 {
                for j in 0..3 {
                    a[i][j] += jac[i] * jac[j];
                }
                b[i] -= jac[i] * res;
            }
        }
        let [sx, sy, sr] = solve3(a, b)?;
        cx += sx;
        cy += sy;
        r += sr;
        if sx.abs() + sy.abs() + sr.abs() < 1e-6 {
            break;
        }
    }
    if !(r.is_finite() && r > 0.0) {
        return None;
    }
    let mut normal = [[0.0; 3]; 3];
    for p in pts {
        let (dx, dy) = (p[0] - mx - cx, p[1] - my - cy);
        let dist = dx.hypot(dy).max(1e-9);
        let jac = [-dx / dist, -dy / dist, -1.0];
        for i in 0..3 {
            for j in 0..3 {
                normal[i][j] += jac[i] * jac[j];
            }
        }
    }
    // The centre's variances: the first two diagonal entries of the
    // normal matrix's inverse.
    let var = |k: usize| {
        let mut e = [0.0; 3];
        e[k] = 1.0;
        solve3(normal, e).map_or(f64::INFINITY, |x| x[k])
    };
    let (vu, vv) = (var(0), var(1));
    let mut sq = 0.0;
    let mut angles: Vec<f64> = pts
        .iter()
        .map(|p| {
            let (dx, dy) = (p[0] - mx - cx, p[1] - my - cy);
            sq += (dx.hypot(dy) - r).powi(2);
            dy.atan2(dx)
        })
        .collect();
    angles.sort_by(f64::total_cmp);
    let tau = std::f64::consts::TAU;
    let widest = angles
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(angles[0] + tau - angles[angles.len() - 1], f64::max);
    let rms = (sq / n).sqrt();
    let s2 = (sq / (n - 3.0).max(1.0)).max(0.01);
    Some(Circle {
        u: cx + mx,
        v: cy + my,
        r,
        rms,
        coverage: tau - widest,
        centre_sigma: (s2 * (vu + vv)).sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arc(c: [f64; 2], r: f64, from: f64, to: f64, n: usize) -> Vec<[f64; 2]> {
        (0..n)
            .map(|i| {
                let a = from + (to - from) * i as f64 / (n - 1) as f64;
                // A little deterministic jitter, like pixel edges.
                let j = 0.15 * ((i * 7919) % 13) as f64 / 13.0 - 0.075;
                [c[0] + (r + j) * a.cos(), c[1] + (r + j) * a.sin()]
            })
            .collect()
    }

    #[test]
    fn an_arc_gives_its_circle_and_its_coverage() {
        let c = fit(&arc([100.3, 50.7], 14.2, 0.5, 4.0, 60)).expect("a circle");
        assert!(
            (c.u - 100.3).abs() < 0.05 && (c.v - 50.7).abs() < 0.05,
            "{c:?}"
        );
        assert!((c.r - 14.2).abs() < 0.05, "{c:?}");
        assert!(c.rms < 0.1, "{c:?}");
        assert!((c.coverage - 3.5).abs() < 0.1, "{c:?}");
        assert!(c.centre_sigma > 0.0 && c.centre_sigma < 0.05, "{c:?}");
        let short = fit(&arc([100.3, 50.7], 14.2, 0.5, 1.5, 20)).expect("a circle");
        assert!(
            short.centre_sigma > 2.0 * c.centre_sigma,
            "{short:?} vs {c:?}"
        );
        let whole = fit(&arc([0.0, 0.0], 5.0, 0.0, 6.2, 40)).expect("a circle");
        assert!(whole.coverage > 6.0, "{whole:?}");
    }

    #[test]
    fn a_line_or_too_few_points_give_none() {
        let line: Vec<[f64; 2]> = (0..10).map(|i| [i as f64, 2.0 * i as f64]).collect();
        assert!(fit(&line).is_none_or(|c| c.r > 1e3));
        assert!(fit(&line[..4]).is_none());
    }
}
