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

use crate::paper::TimesIndex;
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
