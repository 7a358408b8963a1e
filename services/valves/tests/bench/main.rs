//! The gateway against the emulated bench over a real pty, through zenoh:
//! one module per behaviour, in one test binary (each binary links zenoh;
//! one instead of seven saves the links and their disk). Run one with
//! `cargo test -p paul-valves --test bench timing`.

mod estop;
mod kill;
mod noise;
mod refusals;
mod support;
mod timescale;
mod timing;
mod unplug;
