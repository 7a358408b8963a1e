//! The arm's centre line, once for every process: piecewise-constant-
//! curvature kinematics (Webster & Jones 2010) on plain arrays, fast enough
//! for the simulator to run every millisecond in a debug build, and the
//! backbone drawn from them ([`centre_line`]; from a truth's segments,
//! [`truth_centre_line`]) by the simulator, its cameras and the live scene.
//!
//! A segment's bend is a curvature vector `k = (k_x, k_y)` in its base frame:
//! the rotation per mm of arc, about the local x and y axes (local z runs
//! along the segment). Bending toward azimuth φ with curvature κ is
//! `k = κ (−sin φ, cos φ)`. From `n ≥ 3` chambers at azimuths `α_i`, radius
//! `d`, with lengths `l_i = l̄ (1 − κ d cos(α_i − φ))`, the backbone length is
//! the mean `l̄` and `κ d l̄ (cos φ, sin φ) = −(2/n) Σ l_i (cos α_i, sin α_i)`.

use crate::msg::SegmentTruth;

/// A 3-vector.
pub type V3 = [f64; 3];
/// A 3×3 matrix, rows.
pub type M3 = [[f64; 3]; 3];

/// The identity rotation.
pub const IDENTITY: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// `m · v`.
pub fn mul_v(m: &M3, v: &V3) -> V3 {
    [
        m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
        m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
        m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
    ]
}

/// `mᵀ · v`.
pub fn mul_tv(m: &M3, v: &V3) -> V3 {
    [
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    ]
}

/// `a · b`.
pub fn mul_m(a: &M3, b: &M3) -> M3 {
    let mut out = [[0.0; 3]; 3];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, cell) in row.iter_mut().enumerate() {
            *cell = a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j];
        }
    }
    out
}

/// `a + b`.
pub fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `a − b`.
pub fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `a × b`.
pub fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Euclidean norm.
pub fn norm(a: &V3) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// A rigid transform: rotation (local → rig) and origin, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub rot: M3,
    pub pos: V3,
}

impl Frame {
    /// This frame followed by `local` (expressed in this frame).
    pub fn then(&self, local: &Frame) -> Frame {
        Frame {
            rot: mul_m(&self.rot, &local.rot),
            pos: add(&self.pos, &mul_v(&self.rot, &local.pos)),
        }
    }

    /// A point given in this frame, in the parent frame.
    pub fn point(&self, local: &V3) -> V3 {
        add(&self.pos, &mul_v(&self.rot, local))
    }

    /// A straight piece of `len` mm along local z.
    pub fn straight(len: f64) -> Frame {
        Frame {
            rot: IDENTITY,
            pos: [0.0, 0.0, len],
        }
    }
}

impl Default for Frame {
    fn default() -> Self {
        Frame::straight(0.0)
    }
}

/// The end of an arc of length `s` with curvature vector `k`, in its base frame.
pub fn arc(k: [f64; 2], s: f64) -> Frame {
    let kappa = (k[0] * k[0] + k[1] * k[1]).sqrt();
    let theta = kappa * s;
    if theta < 1e-9 {
        return Frame::straight(s);
    }
    // rotation axis a = k/κ, bending direction d = a × z = (a_y, −a_x, 0)
    let (ax, ay) = (k[0] / kappa, k[1] / kappa);
    let (st, ct) = theta.sin_cos();
    let v = 1.0 - ct;
    // Rodrigues with a_z = 0
    let rot = [
        [ct + ax * ax * v, ax * ay * v, ay * st],
        [ax * ay * v, ct + ay * ay * v, -ax * st],
        [-ay * st, ax * st, ct],
    ];
    let radial = v / kappa;
    Frame {
        rot,
        pos: [radial * ay, -radial * ax, st / kappa],
    }
}

/// The frame the arm hangs from: the rig origin, local z along rig −z (local
/// y along rig −y, so the frame stays right-handed).
pub const BASE: Frame = Frame {
    rot: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]],
    pos: [0.0; 3],
};

/// The arm's centre line from [`BASE`]: `per_segment` (at least 2) points
/// along each segment's arc (curvature `k[j]`, length `len[j]`), base to
/// end, then the end of the connector below it.
pub fn centre_line(connector_mm: f64, k: &[[f64; 2]], len: &[f64], per_segment: usize) -> Vec<V3> {
    let n = per_segment.max(2);
    let mut out = Vec::with_capacity(k.len() * (n + 1));
    let mut base = BASE;
    for (kj, lj) in k.iter().zip(len) {
        for i in 0..n {
            let s = lj * i as f64 / (n - 1) as f64;
            out.push(base.point(&arc(*kj, s).pos));
        }
        let end = base.then(&arc(*kj, *lj));
        out.push(end.point(&[0.0, 0.0, connector_mm]));
        base = end.then(&Frame::straight(connector_mm));
    }
    out
}

/// A segment's curvature vector in its base frame from its truth: the
/// truth's azimuth is seen from above, and the local frame has y flipped
/// (local φ = −azimuth), so `k = κ (−sin φ, cos φ)`.
pub fn curvature(seg: &SegmentTruth) -> [f64; 2] {
    let phi = -seg.bend_azimuth_deg.to_radians();
    [
        -phi.sin() * seg.curvature_per_mm,
        phi.cos() * seg.curvature_per_mm,
    ]
}

/// [`centre_line`] of the bends a truth reports.
pub fn truth_centre_line(
    connector_mm: f64,
    segments: &[SegmentTruth],
    per_segment: usize,
) -> Vec<V3> {
    let k: Vec<[f64; 2]> = segments.iter().map(curvature).collect();
    let len: Vec<f64> = segments.iter().map(|s| s.length_mm).collect();
    centre_line(connector_mm, &k, &len, per_segment)
}

/// Free curvature and backbone length of a segment from its chamber lengths;
/// chamber `i` of `n` sits at local azimuth `azimuth(i)`, `offset` mm off axis.
pub fn curvature_from_lengths(lengths: &[f64], azimuths: &[f64], offset: f64) -> ([f64; 2], f64) {
    let n = lengths.len() as f64;
    let mean = lengths.iter().sum::<f64>() / n;
    let (mut ux, mut uy) = (0.0, 0.0);
    for (l, a) in lengths.iter().zip(azimuths) {
        ux -= l * a.cos();
        uy -= l * a.sin();
    }
    ux *= 2.0 / n;
    uy *= 2.0 / n;
    // κ d l̄ (cos φ, sin φ) = u  →  k = κ (−sin φ, cos φ) = (−u_y, u_x)/(d l̄)
    let s = 1.0 / (offset * mean);
    ([-uy * s, ux * s], mean)
}

/// The angle between a frame's local z axis and another's, degrees.
pub fn axis_angle_deg(a: &M3, b: &M3) -> f64 {
    let za = [a[0][2], a[1][2], a[2][2]];
    let zb = [b[0][2], b[1][2], b[2][2]];
    let c = (za[0] * zb[0] + za[1] * zb[1] + za[2] * zb[2]).clamp(-1.0, 1.0);
    c.acos().to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn quarter_circle_toward_x() {
        // k about +y bends the segment toward +x
        let r = 100.0;
        let f = arc([0.0, 1.0 / r], r * PI / 2.0);
        assert!(
            close(f.pos[0], r) && close(f.pos[1], 0.0) && close(f.pos[2], r),
            "{f:?}"
        );
        // the end's axis points along +x
        assert!(close(f.rot[0][2], 1.0), "{f:?}");
    }

    #[test]
    fn arc_rotation_is_orthonormal_and_small_bend_is_continuous() {
        let f = arc([0.003, -0.004], 100.0);
        let rtr = mul_m(
            &[
                [f.rot[0][0], f.rot[1][0], f.rot[2][0]],
                [f.rot[0][1], f.rot[1][1], f.rot[2][1]],
                [f.rot[0][2], f.rot[1][2], f.rot[2][2]],
            ],
            &f.rot,
        );
        for (i, row) in rtr.iter().enumerate() {
            for (j, x) in row.iter().enumerate() {
                assert!(close(*x, if i == j { 1.0 } else { 0.0 }));
            }
        }
        let a = arc([1e-12, 0.0], 100.0);
        let b = arc([1e-8, 0.0], 100.0);
        assert!(norm(&sub(&a.pos, &b.pos)) < 1e-3);
    }

    #[test]
    fn elongated_chamber_bends_away_from_itself() {
        let az = [0.0, 2.0 * PI / 3.0, 4.0 * PI / 3.0];
        let d = 12.0;
        let (k, mean) = curvature_from_lengths(&[110.0, 100.0, 100.0], &az, d);
        assert!(close(mean, 310.0 / 3.0));
        let f = arc(k, mean);
        assert!(f.pos[0] < -1.0 && f.pos[1].abs() < 1e-9, "{f:?}");
        // and the inverse: lengths from that curvature reproduce the input
        let kappa = (k[0] * k[0] + k[1] * k[1]).sqrt();
        let phi = (-k[0]).atan2(k[1]);
        for (l, a) in [110.0, 100.0, 100.0].iter().zip(az) {
            assert!(close(mean * (1.0 - kappa * d * (a - phi).cos()), *l));
        }
    }
}
