//! The look-up table: every sample of the loaded datasets (and the live ones)
//! as inflation times in ms and the pose they produced, with KD-trees
//! (`kiddo`) over the 9-D time space ([`TimesIndex`]: one tree per pattern of
//! zero channels) and the 3-D position space.
//!
//! Trees are immutable; [`Table::push`] appends a sample and the trees are
//! rebuilt lazily by [`Table::reindex`].

use std::num::NonZeroUsize;

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use kiddo::SquaredEuclidean;
use paul_common::msg::{DatasetSample, QuatWxyz, Vec3};

use crate::SolverError;

/// The arm's layout (3 segments × 3 bladders): the solver works in these
/// fixed dimensions, and refuses samples of another arm.
pub use paul_protocol::paul::{BLADDERS_PER_SEGMENT as PER_SEGMENT, CHANNELS, SEGMENTS};

/// A time vector, ms, one per channel.
pub type Times = [f64; CHANNELS];

/// One row of the table.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Inflation times, ms.
    pub times_ms: Times,
    /// Tip position, mm.
    pub position_mm: Vec3,
    /// Orientation `[w,x,y,z]`, sign chosen with `w ≥ 0`.
    pub quaternion_wxyz: QuatWxyz,
    /// Orientation as stored, Z-Y-X Euler degrees (the paper averages these).
    pub euler_zyx_deg: [f64; 3],
    /// Index of the dataset id in [`Table::datasets`].
    pub dataset: usize,
    /// The sample's index in its dataset.
    pub index: u64,
}

type Tree3 = ImmutableKdTree<f64, u64, 3, 32>;

/// The table of samples and its search trees.
#[derive(Clone, Default)]
pub struct Table {
    entries: Vec<Entry>,
    datasets: Vec<String>,
    rig: Option<String>,
    t_max_ms: f64,
    times_index: Option<TimesIndex>,
    pos_tree: Option<Tree3>,
    indexed: usize,
}

impl std::fmt::Debug for Table {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Table")
            .field("samples", &self.entries.len())
            .field("datasets", &self.datasets)
            .field("t_max_ms", &self.t_max_ms)
            .finish()
    }
}

impl Table {
    /// An empty table that accepts samples of rig `rig` (any rig if `None`).
    pub fn new(rig: Option<String>) -> Self {
        Self {
            rig,
            ..Self::default()
        }
    }

    /// A table of `samples`, indexed.
    pub fn from_samples<'a>(
        rig: Option<String>,
        samples: impl IntoIterator<Item = &'a DatasetSample>,
    ) -> Result<Self, SolverError> {
        let mut t = Self::new(rig);
        for s in samples {
            t.push(s)?;
        }
        t.reindex();
        Ok(t)
    }

    /// Appends one sample after checking it; call [`Table::reindex`] before
    /// searching.
    pub fn push(&mut self, s: &DatasetSample) -> Result<(), SolverError> {
        let bad = |why: String| SolverError::BadSample {
            dataset: s.dataset.clone(),
            index: s.index,
            why,
        };
        if let Some(rig) = &self.rig {
            if &s.rig != rig {
                return Err(SolverError::ForeignSample {
                    dataset: s.dataset.clone(),
                    rig: s.rig.clone(),
                    expected: rig.clone(),
                });
            }
        }
        if s.times_pct.len() != CHANNELS {
            return Err(bad(format!(
                "{} times, expected {CHANNELS}",
                s.times_pct.len()
            )));
        }
        if !(s.t_max_ms.is_finite() && s.t_max_ms > 0.0) {
            return Err(bad(format!("t_max_ms {} is not positive", s.t_max_ms)));
        }
        let finite = s.times_pct.iter().all(|v| v.is_finite())
            && s.position_mm.iter().all(|v| v.is_finite())
            && s.quaternion_wxyz.iter().all(|v| v.is_finite())
            && s.euler_zyx_deg.iter().all(|v| v.is_finite());
        if !finite {
            return Err(bad("a value is NaN or infinite".into()));
        }
        if s.times_pct
            .iter()
            .any(|p| !(-1e-9..=100.0 + 1e-9).contains(p))
        {
            return Err(bad("a time is outside 0..100 %".into()));
        }
        let mut times_ms = [0.0; CHANNELS];
        for (t, p) in times_ms.iter_mut().zip(&s.times_pct) {
            *t = p.clamp(0.0, 100.0) * s.t_max_ms / 100.0;
        }
        let dataset = match self.datasets.iter().position(|d| d == &s.dataset) {
            Some(i) => i,
            None => {
                self.datasets.push(s.dataset.clone());
                self.datasets.len() - 1
            }
        };
        let mut q = s.quaternion_wxyz;
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm < 1e-9 {
            return Err(bad("the quaternion is zero".into()));
        }
        let sign = if q[0] < 0.0 { -1.0 } else { 1.0 };
        q.iter_mut().for_each(|v| *v *= sign / norm);
        self.t_max_ms = self.t_max_ms.max(s.t_max_ms);
        self.entries.push(Entry {
            times_ms,
            position_mm: s.position_mm,
            quaternion_wxyz: q,
            euler_zyx_deg: s.euler_zyx_deg,
            dataset,
            index: s.index,
        });
        Ok(())
    }

    /// Rebuilds the trees if samples were added since the last build.
    pub fn reindex(&mut self) {
        if self.indexed == self.entries.len() && self.times_index.is_some() {
            return;
        }
        let pos: Vec<[f64; 3]> = self.entries.iter().map(|e| e.position_mm).collect();
        self.times_index = Some(TimesIndex::new(&self.entries));
        self.pos_tree = Some(Tree3::new_from_slice(&pos));
        self.indexed = self.entries.len();
    }

    /// The rows.
    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the table has no rows.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Dataset ids, in the order first seen.
    pub fn datasets(&self) -> &[String] {
        &self.datasets
    }

    /// The largest `t_max_ms` of the samples (0 when empty).
    pub fn t_max_ms(&self) -> f64 {
        self.t_max_ms
    }

    /// The `n` rows nearest `times` (ms) in time space: `(row, distance)`,
    /// nearest first. Only rows indexed by the last [`Table::reindex`].
    pub fn nearest_times(&self, times: &Times, n: usize) -> Vec<(usize, f64)> {
        match &self.times_index {
            Some(index) => index.nearest(times, n),
            None => Vec::new(),
        }
    }

    /// The `n` rows nearest `position` (mm): `(row, distance)`, nearest first.
    pub fn nearest_position(&self, position: &Vec3, n: usize) -> Vec<(usize, f64)> {
        search(self.pos_tree.as_ref(), position, n)
    }
}

fn search(tree: Option<&Tree3>, q: &[f64; 3], n: usize) -> Vec<(usize, f64)> {
    let (Some(tree), Some(n)) = (tree, NonZeroUsize::new(n)) else {
        return Vec::new();
    };
    if tree.size() == 0 {
        return Vec::new();
    }
    tree.nearest_n::<SquaredEuclidean>(q, n)
        .into_iter()
        .map(|nn| (nn.item as usize, nn.distance.max(0.0).sqrt()))
        .collect()
}

/// Brute-force linear scan (what the paper's MATLAB did): the `n` rows
/// nearest `times`. For the benchmark and for checking the trees.
pub fn linear_nearest_times(entries: &[Entry], times: &Times, n: usize) -> Vec<(usize, f64)> {
    let mut all: Vec<(usize, f64)> = entries
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let d: f64 = e
                .times_ms
                .iter()
                .zip(times)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            (i, d.sqrt())
        })
        .collect();
    let n = n.min(all.len());
    if n == 0 {
        return Vec::new();
    }
    all.select_nth_unstable_by(n - 1, |a, b| a.1.total_cmp(&b.1));
    all.truncate(n);
    all.sort_by(|a, b| a.1.total_cmp(&b.1));
    all
}

/// Inflated channels of a row under the paper's rules: two per segment.
const FREE: usize = 2 * SEGMENTS;

type Tree6 = ImmutableKdTree<f64, u64, FREE, 32>;
type Tree9 = ImmutableKdTree<f64, u64, CHANNELS, 32>;

/// Exact nearest neighbours in the 9-D time space, for tables sampled under
/// the paper's rules.
///
/// One KD-tree over all nine times prunes badly on such data: a third of
/// every coordinate is exactly zero, and a query's own zero coordinates lie
/// on the splitting planes, so every split on them searches both sides.
/// Here the rows are grouped by which channels are zero (27 groups of six
/// inflated channels under the rules), each group a 6-D tree over its inflated
/// channels. A row of group G is at squared distance `Σ_{c zero in G} q_c²`
/// plus its 6-D distance from query `q`: groups are searched in the order of
/// that first term and skipped once it exceeds the k-th distance found.
/// Rows of any other pattern go to one 9-D tree searched last with the same
/// bound. Same answers as a linear scan (up to the order of exact ties).
#[derive(Clone)]
pub struct TimesIndex {
    groups: Vec<Group>,
    rest_rows: Vec<usize>,
    rest: Option<Tree9>,
}

#[derive(Clone)]
struct Group {
    zeros: Vec<usize>,
    free: [usize; FREE],
    rows: Vec<usize>,
    tree: Tree6,
}

impl std::fmt::Debug for TimesIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TimesIndex")
            .field("groups", &self.groups.len())
            .field("rest", &self.rest_rows.len())
            .finish()
    }
}

impl TimesIndex {
    /// Indexes the times of `entries` (row `i` is `entries[i]`).
    pub fn new(entries: &[Entry]) -> Self {
        let points: Vec<Times> = entries.iter().map(|e| e.times_ms).collect();
        Self::from_points(&points)
    }

    /// Indexes `points` (row `i` is `points[i]`; any scaling of the times
    /// that keeps zeros zero, e.g. the GP's length-scaled space).
    pub fn from_points(points: &[Times]) -> Self {
        let mut by_mask: std::collections::BTreeMap<u16, Vec<usize>> = Default::default();
        let mut rest_rows = Vec::new();
        for (i, p) in points.iter().enumerate() {
            let mask = (0..CHANNELS)
                .filter(|&c| p[c] == 0.0)
                .fold(0u16, |m, c| m | 1 << c);
            if mask.count_ones() as usize == CHANNELS - FREE {
                by_mask.entry(mask).or_default().push(i);
            } else {
                rest_rows.push(i);
            }
        }
        let groups = by_mask
            .into_iter()
            .map(|(mask, rows)| {
                let zeros: Vec<usize> = (0..CHANNELS).filter(|&c| mask & (1 << c) != 0).collect();
                let mut free = [0; FREE];
                for (f, c) in free
                    .iter_mut()
                    .zip((0..CHANNELS).filter(|&c| mask & (1 << c) == 0))
                {
                    *f = c;
                }
                let pts: Vec<[f64; FREE]> =
                    rows.iter().map(|&r| free.map(|c| points[r][c])).collect();
                Group {
                    zeros,
                    free,
                    rows,
                    tree: Tree6::new_from_slice(&pts),
                }
            })
            .collect();
        let rest = (!rest_rows.is_empty()).then(|| {
            let pts: Vec<Times> = rest_rows.iter().map(|&r| points[r]).collect();
            Tree9::new_from_slice(&pts)
        });
        Self {
            groups,
            rest_rows,
            rest,
        }
    }

    /// The `k` rows nearest `q` (ms): `(row, distance)`, nearest first.
    pub fn nearest(&self, q: &Times, k: usize) -> Vec<(usize, f64)> {
        let Some(kk) = NonZeroUsize::new(k) else {
            return Vec::new();
        };
        // (squared distance, row), ascending, at most k
        let mut best: Vec<(f64, usize)> = Vec::with_capacity(k + 1);
        let bound = |best: &Vec<(f64, usize)>| {
            if best.len() < k {
                f64::INFINITY
            } else {
                best[k - 1].0
            }
        };
        let take = |best: &mut Vec<(f64, usize)>, d2: f64, row: usize| {
            if d2 < bound(best) {
                let at = best.partition_point(|b| (b.0, b.1) < (d2, row));
                best.insert(at, (d2, row));
                best.truncate(k);
            }
        };
        let mut order: Vec<(f64, usize)> = self
            .groups
            .iter()
            .enumerate()
            .map(|(g, grp)| (grp.zeros.iter().map(|&c| q[c] * q[c]).sum(), g))
            .collect();
        order.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        for (lb, g) in order {
            let limit = bound(&best);
            if lb >= limit {
                break;
            }
            let grp = &self.groups[g];
            let qp = grp.free.map(|c| q[c]);
            let found = if limit.is_finite() {
                grp.tree
                    .nearest_n_within::<SquaredEuclidean>(&qp, limit - lb, kk, false)
            } else {
                grp.tree.nearest_n::<SquaredEuclidean>(&qp, kk)
            };
            for nn in found {
                take(&mut best, lb + nn.distance, grp.rows[nn.item as usize]);
            }
        }
        if let Some(tree) = &self.rest {
            let limit = bound(&best);
            let found = if limit.is_finite() {
                tree.nearest_n_within::<SquaredEuclidean>(q, limit, kk, false)
            } else {
                tree.nearest_n::<SquaredEuclidean>(q, kk)
            };
            for nn in found {
                take(&mut best, nn.distance, self.rest_rows[nn.item as usize]);
            }
        }
        best.into_iter()
            .map(|(d2, row)| (row, d2.max(0.0).sqrt()))
            .collect()
    }
}
