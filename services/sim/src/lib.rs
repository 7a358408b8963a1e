//! paul-sim.

pub mod generator;
pub mod physics;

pub mod service;

pub mod render;
