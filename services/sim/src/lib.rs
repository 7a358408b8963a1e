//! paul-sim.
