//! The arm's kinematics from measured datasets, plain and synchronous (no
//! zenoh): what the solver service (`paul-solver`) serves on
//! `<ns>/solver/{fk,ik,suggest,info}` (DESIGN §9) and what `paulctl` runs
//! in-process. [`Solver`] holds:
//! - [`table`]: every sample of the loaded MCAP datasets (and live ones from
//!   `<ns>/dataset/sample`), KD-trees over time and position space;
//! - [`paper`]: the paper's table look-up, exactly (the `paper` method);
//! - [`gp`], [`gp_fit`], [`projection`]: the `default` forward model, a
//!   Gaussian process whose hyper-parameters come from the marginal
//!   likelihood of the data it is given, projected on a basis of its rows
//!   when the table is large;
//! - [`linalg`]: blocked Cholesky factorisations and triangular solves;
//! - [`ik`]: the `default` inverse, one solution branch at a time, bounded
//!   least squares on the forward model, always inside the rig policy;
//! - [`suggest`]: the next samples to measure, even over the bladder
//!   patterns and filling the table's holes;
//! - [`eval`]: the paper's validation (held-out FK error; IK answers run on a
//!   rig or on the simulated physics, reached pose measured).

// Numeric kernels index several arrays by one channel index.
#![allow(clippy::needless_range_loop)]

pub mod eval;
pub mod gp;
pub mod gp_fit;
pub mod ik;
pub mod linalg;
pub mod paper;
pub mod projection;
pub mod solver;
pub mod suggest;
pub mod table;

use std::path::{Path, PathBuf};

pub use solver::{Solver, SolverConfig};
pub use table::Table;

/// What can go wrong loading data or fitting.
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    #[error("dataset {}: no such file (check `[solver] datasets` in the rig file or --dataset)", .0.display())]
    Missing(PathBuf),
    #[error("dataset {}: {}", .0.display(), .1)]
    Read(PathBuf, String),
    #[error("dataset {}: holds no dataset samples", .0.display())]
    EmptyFile(PathBuf),
    #[error("dataset `{dataset}` is from rig `{rig}`, not this rig (`{expected}`): load a dataset of this rig")]
    ForeignSample {
        dataset: String,
        rig: String,
        expected: String,
    },
    #[error("dataset `{dataset}` sample {index}: {why}")]
    BadSample {
        dataset: String,
        index: u64,
        why: String,
    },
    #[error("the table has fewer than 2 samples: nothing to fit")]
    Empty,
    #[error("the kernel matrix is not positive definite")]
    Singular,
}

/// Reads the dataset files into one table of rig `rig` (any rig if `None`).
/// A missing, empty, non-MCAP or foreign file is an error naming it.
pub fn load_table(paths: &[PathBuf], rig: Option<String>) -> Result<Table, SolverError> {
    let mut table = Table::new(rig);
    for path in paths {
        load_into(&mut table, path)?;
    }
    table.reindex();
    Ok(table)
}

fn load_into(table: &mut Table, path: &Path) -> Result<(), SolverError> {
    if !path.exists() {
        return Err(SolverError::Missing(path.to_path_buf()));
    }
    let ds = paul_common::dataset::read_dataset(path)
        .map_err(|e| SolverError::Read(path.to_path_buf(), e.to_string()))?;
    if ds.samples.is_empty() {
        return Err(SolverError::EmptyFile(path.to_path_buf()));
    }
    for s in &ds.samples {
        table.push(s)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests;
