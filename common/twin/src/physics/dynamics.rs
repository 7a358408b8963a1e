//! Gravity, payload and the arm's second-order settling.
//!
//! Each segment's curvature `k` is pulled toward its equilibrium
//! `k₀ + M/EI`: the chambers' free curvature `k₀` plus the bending moment `M`
//! of everything hanging below the segment's midpoint (own lower half,
//! connectors, segments below, beacon, payload), taken about the midpoint in
//! the segment's local frame. The weight distal to a segment therefore
//! reduces its bend, most for the top segment and a heavy tip payload.
//! Motion is a lightly damped second-order response,
//! `k̈ = ω² (k_eq − k) − 2ζω k̇`, so the tip rings after a move;
//! [`Mechanics::relax`] jumps straight to the equilibrium the response settles to.

use paul_common::config::SimParams;

use paul_common::backbone::{arc, cross, mul_tv, sub, Frame, BASE, V3};

/// Standard gravity, m/s².
pub const GRAVITY: f64 = 9.81;

/// Most segments an arm may have (the bench drives 12 channels).
pub const MAX_SEGMENTS: usize = 4;

/// The rigid body parts and masses, from the parameters.
#[derive(Debug, Clone)]
pub struct Body {
    pub base: Frame,
    pub segment_mass_kg: f64,
    pub connector_mm: f64,
    pub connector_mass_kg: f64,
    pub rod_mm: f64,
    pub tip_mass_kg: f64,
    pub stiffness: f64,
    pub omega: f64,
    pub zeta: f64,
}

impl Body {
    /// The body of `p`; the arm hangs from the rig origin, local z = rig −z.
    pub fn new(p: &SimParams) -> Self {
        Self {
            base: BASE,
            segment_mass_kg: p.segment_mass_g * 1e-3,
            connector_mm: p.connector_length_mm,
            connector_mass_kg: p.connector_mass_g * 1e-3,
            rod_mm: p.rod_length_mm,
            tip_mass_kg: (p.beacon_mass_g + p.payload_g) * 1e-3,
            stiffness: p.bending_stiffness_nmm2,
            omega: 2.0 * std::f64::consts::PI * p.natural_frequency_hz,
            zeta: p.damping_ratio,
        }
    }
}

/// Frames along the arm for one configuration.
#[derive(Debug, Clone, Default)]
pub struct Chain {
    /// Base frame of each segment.
    pub seg_base: Vec<Frame>,
    /// End frame of each segment.
    pub seg_end: Vec<Frame>,
    /// The beacon rod's end (the green sphere), axis along the rod.
    pub tip: Frame,
}

/// Frames of the arm with curvatures `k` and backbone lengths `len`.
pub fn chain(body: &Body, k: &[[f64; 2]], len: &[f64]) -> Chain {
    let mut c = Chain::default();
    let mut f = body.base;
    for (kj, lj) in k.iter().zip(len) {
        c.seg_base.push(f);
        let end = f.then(&arc(*kj, *lj));
        c.seg_end.push(end);
        f = end.then(&Frame::straight(body.connector_mm));
    }
    c.tip = f.then(&Frame::straight(body.rod_mm));
    c
}

/// Bending moments about each segment's midpoint, in its local frame, N·mm.
pub fn bending_moments(body: &Body, k: &[[f64; 2]], len: &[f64], out: &mut [[f64; 2]]) {
    let n = k.len();
    // per segment: midpoint frame, and mass / first moment of the parts between
    // this midpoint and the next segment's midpoint
    let mut mid = [Frame::straight(0.0); MAX_SEGMENTS];
    let mut m_part = [0.0; MAX_SEGMENTS];
    let mut r_part = [[0.0; 3]; MAX_SEGMENTS];
    let mut f = body.base;
    let quarter = 0.25 * body.segment_mass_kg;
    let mut prev: Option<usize> = None;
    for j in 0..n {
        let l = len[j];
        // lower half of the previous segment belongs before this midpoint; the
        // upper half of this one too
        let add = |m: f64, r: V3, part: &mut [f64], rp: &mut [V3], idx: usize| {
            part[idx] += m;
            for a in 0..3 {
                rp[idx][a] += m * r[a];
            }
        };
        for s in [0.125, 0.375] {
            let p = f.point(&arc(k[j], l * s).pos);
            if let Some(i) = prev {
                add(quarter, p, &mut m_part, &mut r_part, i);
            }
        }
        mid[j] = f.then(&arc(k[j], 0.5 * l));
        prev = Some(j);
        for s in [0.625, 0.875] {
            let p = f.point(&arc(k[j], l * s).pos);
            add(quarter, p, &mut m_part, &mut r_part, j);
        }
        let end = f.then(&arc(k[j], l));
        let cm = end.point(&[0.0, 0.0, 0.5 * body.connector_mm]);
        add(body.connector_mass_kg, cm, &mut m_part, &mut r_part, j);
        f = end.then(&Frame::straight(body.connector_mm));
    }
    if n > 0 {
        let tip = f.point(&[0.0, 0.0, body.rod_mm]);
        for a in 0..3 {
            r_part[n - 1][a] += body.tip_mass_kg * tip[a];
        }
        m_part[n - 1] += body.tip_mass_kg;
    }
    // suffix sums from the tip up; the first half of segment j's own mass sits
    // above its midpoint, so it was attributed to segment j − 1 above
    let (mut sm, mut sr) = (0.0, [0.0; 3]);
    for j in (0..n).rev() {
        sm += m_part[j];
        for a in 0..3 {
            sr[a] += r_part[j][a];
        }
        let p = mid[j].pos;
        let arm = sub(&sr, &[sm * p[0], sm * p[1], sm * p[2]]);
        let m_rig = cross(&arm, &[0.0, 0.0, -GRAVITY]);
        let m_loc = mul_tv(&mid[j].rot, &m_rig);
        out[j] = [m_loc[0], m_loc[1]];
    }
}

/// Curvature state of the arm and its rates.
#[derive(Debug, Clone)]
pub struct Mechanics {
    pub k: Vec<[f64; 2]>,
    pub kd: Vec<[f64; 2]>,
    pub k_free: Vec<[f64; 2]>,
    pub len: Vec<f64>,
}

impl Mechanics {
    /// A straight arm at rest with `segments` segments of `len` mm.
    pub fn new(segments: usize, len: f64) -> Self {
        Self {
            k: vec![[0.0; 2]; segments],
            kd: vec![[0.0; 2]; segments],
            k_free: vec![[0.0; 2]; segments],
            len: vec![len; segments],
        }
    }

    fn equilibrium_of(&self, body: &Body, k: &[[f64; 2]], out: &mut [[f64; 2]]) {
        bending_moments(body, k, &self.len, out);
        for (o, k0) in out.iter_mut().zip(&self.k_free) {
            o[0] = k0[0] + o[0] / body.stiffness;
            o[1] = k0[1] + o[1] / body.stiffness;
        }
    }

    /// One semi-implicit Euler step of `dt` seconds.
    pub fn step(&mut self, body: &Body, dt: f64) {
        let mut eq = [[0.0; 2]; MAX_SEGMENTS];
        let n = self.k.len();
        self.equilibrium_of(body, &self.k, &mut eq[..n]);
        let (w2, c) = (body.omega * body.omega, 2.0 * body.zeta * body.omega);
        for ((k, kd), e) in self.k.iter_mut().zip(&mut self.kd).zip(&eq) {
            for a in 0..2 {
                let acc = w2 * (e[a] - k[a]) - c * kd[a];
                kd[a] += acc * dt;
                k[a] += kd[a] * dt;
            }
        }
    }

    /// Jumps to the static equilibrium (at rest) the motion settles to.
    pub fn relax(&mut self, body: &Body) {
        let n = self.k.len();
        let mut eq = [[0.0; 2]; MAX_SEGMENTS];
        for _ in 0..500 {
            let k = self.k.clone();
            self.equilibrium_of(body, &k, &mut eq[..n]);
            let mut change: f64 = 0.0;
            for ((k, e), len) in self.k.iter_mut().zip(&eq).zip(&self.len) {
                for a in 0..2 {
                    let d = e[a] - k[a];
                    change = change.max(d.abs() * len);
                    k[a] += 0.8 * d;
                }
            }
            if change < 1e-12 {
                break;
            }
        }
        for kd in &mut self.kd {
            *kd = [0.0; 2];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hanging_straight_has_no_moment() {
        let body = Body::new(&SimParams::default());
        let mut out = [[1.0; 2]; 3];
        bending_moments(&body, &[[0.0; 2]; 3], &[100.0; 3], &mut out);
        for m in out {
            assert!(m[0].abs() < 1e-9 && m[1].abs() < 1e-9, "{m:?}");
        }
    }

    #[test]
    fn gravity_opposes_the_bend() {
        let body = Body::new(&SimParams::default());
        let mut m = Mechanics::new(3, 100.0);
        m.k_free[0] = [0.0, 0.006];
        m.k = m.k_free.clone();
        m.relax(&body);
        assert!(m.k[0][1] > 0.0 && m.k[0][1] < 0.006, "{:?}", m.k);
        // the unactuated segments below curve back toward vertical
        assert!(m.k[1][1] < 0.0, "{:?}", m.k);
    }

    #[test]
    fn motion_settles_to_the_relaxed_state() {
        let body = Body::new(&SimParams::default());
        let mut m = Mechanics::new(3, 100.0);
        m.k_free[1] = [0.004, -0.002];
        let mut r = m.clone();
        r.relax(&body);
        for _ in 0..20_000 {
            m.step(&body, 1e-3);
        }
        for j in 0..3 {
            for a in 0..2 {
                assert!((m.k[j][a] - r.k[j][a]).abs() < 1e-9, "{:?} {:?}", m.k, r.k);
            }
        }
    }
}
