//! paul-solver.
