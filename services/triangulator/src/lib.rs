//! paul-triangulator.
