//! The paper's table look-up (§4.4), exactly: the baseline `paper` method.
//!
//! Forward: the 3 samples nearest the query in 9-D time space, weighted by the
//! inverse of their Euclidean distance; an exact match returns that sample.
//! Position and Euler angles are averaged as the paper stores them.
//!
//! Inverse: the 3 samples nearest the target *position*, the inverse-distance
//! weighted mean of their time vectors. That raw mean is not something the rig
//! may run: the three neighbours almost never leave the same bladder of a
//! segment at zero, so the mean inflates all three bladders of some segment
//! (about 98 % of targets on the simulated rig's datasets, see the tests), and
//! the rig policy (at most two inflated bladders per segment) refuses it. So,
//! as the rig requires, in each segment the smallest of the three times is
//! set to zero.
//!
//! The nearest samples in time space come from the table's
//! [`TimesIndex`](crate::table::TimesIndex).

use paul_common::geometry::{euler_zyx_deg, quat_from_euler_zyx_deg, quat_wxyz};
use paul_common::msg::{Pose, Vec3};

use crate::table::{Table, Times, CHANNELS, PER_SEGMENT};

/// Neighbours the paper uses.
pub const K: usize = 3;
/// A distance below this (ms or mm) is an exact match.
pub const EXACT: f64 = 1e-9;

/// Inverse-distance weights of `(row, distance)` neighbours; an exact match
/// gets all the weight.
pub fn idw(neighbours: &[(usize, f64)]) -> Vec<f64> {
    if let Some(i) = neighbours.iter().position(|&(_, d)| d < EXACT) {
        return (0..neighbours.len())
            .map(|j| if j == i { 1.0 } else { 0.0 })
            .collect();
    }
    let w: Vec<f64> = neighbours.iter().map(|&(_, d)| 1.0 / d).collect();
    let sum: f64 = w.iter().sum();
    w.into_iter().map(|v| v / sum).collect()
}

/// Forward kinematics, the paper's way. `None` for an empty table.
pub fn fk(table: &Table, times: &Times) -> Option<(Pose, Vec<usize>)> {
    let nn = table.nearest_times(times, K);
    if nn.is_empty() {
        return None;
    }
    Some((blend_poses(table, &nn), nn.iter().map(|n| n.0).collect()))
}

/// The IDW mean of the neighbours' poses (position and Euler angles).
pub fn blend_poses(table: &Table, nn: &[(usize, f64)]) -> Pose {
    let w = idw(nn);
    let mut p = [0.0; 3];
    let mut e = [0.0; 3];
    for (&(row, _), wi) in nn.iter().zip(&w) {
        let entry = &table.entries()[row];
        for k in 0..3 {
            p[k] += wi * entry.position_mm[k];
            e[k] += wi * entry.euler_zyx_deg[k];
        }
    }
    let q = quat_from_euler_zyx_deg(e);
    Pose {
        position_mm: p,
        quaternion_wxyz: quat_wxyz(&q),
        euler_zyx_deg: euler_zyx_deg(&q),
    }
}

/// What the paper's inverse gives.
#[derive(Debug, Clone, PartialEq)]
pub struct PaperIk {
    /// The times the rig runs: the raw mean with the smallest time of each
    /// segment set to zero.
    pub times_ms: Times,
    /// The raw weighted mean of the neighbours' times.
    pub raw_mean_ms: Times,
    /// The neighbours' rows.
    pub neighbours: Vec<usize>,
}

impl PaperIk {
    /// Whether the raw mean inflates all three bladders of some segment.
    pub fn raw_mean_violates_policy(&self) -> bool {
        self.raw_mean_ms
            .chunks(PER_SEGMENT)
            .any(|seg| seg.iter().all(|&t| t > 0.0))
    }
}

/// Inverse kinematics, the paper's way. `None` for an empty table.
pub fn ik(table: &Table, target: &Vec3) -> Option<PaperIk> {
    let nn = table.nearest_position(target, K);
    if nn.is_empty() {
        return None;
    }
    let w = idw(&nn);
    let mut raw = [0.0; CHANNELS];
    for (&(row, _), wi) in nn.iter().zip(&w) {
        for (r, t) in raw.iter_mut().zip(&table.entries()[row].times_ms) {
            *r += wi * t;
        }
    }
    Some(PaperIk {
        times_ms: zero_smallest_per_segment(&raw),
        raw_mean_ms: raw,
        neighbours: nn.iter().map(|n| n.0).collect(),
    })
}

/// In each segment, the smallest of the three times set to zero (so at most
/// two bladders of a segment are inflated).
pub fn zero_smallest_per_segment(times: &Times) -> Times {
    let mut out = *times;
    for seg in out.chunks_mut(PER_SEGMENT) {
        let (mut lo, mut lo_v) = (0, f64::INFINITY);
        for (i, &v) in seg.iter().enumerate() {
            if v < lo_v {
                lo = i;
                lo_v = v;
            }
        }
        seg[lo] = 0.0;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::table::{linear_nearest_times, Entry, TimesIndex};
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_pattern_index_finds_what_a_linear_scan_finds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let mut entries: Vec<Entry> = (0..3000)
            .map(|i| Entry {
                times_ms: crate::suggest::draw(&mut rng, 1000.0),
                position_mm: [0.0; 3],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                euler_zyx_deg: [0.0; 3],
                dataset: 0,
                index: i,
            })
            .collect();
        // rows of other patterns: all three bladders of a segment, or none
        for i in 0..50 {
            let mut t = crate::suggest::draw(&mut rng, 1000.0);
            t[i % CHANNELS] = rng.gen_range(0.0..1000.0);
            t[(i + 4) % CHANNELS] = 0.0;
            entries[i * 7].times_ms = t;
        }
        let index = TimesIndex::new(&entries);
        for i in 0..300 {
            let q = if i % 3 == 0 {
                entries[i].times_ms // an exact match
            } else {
                let mut q = crate::suggest::draw(&mut rng, 1000.0);
                if i % 5 == 0 {
                    q[i % CHANNELS] = rng.gen_range(0.0..1000.0); // off the rules
                }
                q
            };
            for k in [1, 3, 8] {
                let got = index.nearest(&q, k);
                let want = linear_nearest_times(&entries, &q, k);
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(&want) {
                    assert!((g.1 - w.1).abs() < 1e-9, "{got:?} vs {want:?}");
                }
            }
        }
        assert!(index.nearest(&entries[0].times_ms, 0).is_empty());
        assert!(TimesIndex::new(&[])
            .nearest(&entries[0].times_ms, 3)
            .is_empty());
    }
}
