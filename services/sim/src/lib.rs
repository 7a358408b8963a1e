//! paul-sim.

pub mod physics;

pub mod service;
