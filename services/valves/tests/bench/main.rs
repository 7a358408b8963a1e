//! The gateway against the emulated bench over a real pty, through zenoh:
//! one module per behaviour, in one test binary (each binary links zenoh;
//! one instead of seven saves the links and their disk). Run one with
//! `cargo test -p paul-valves --test bench timing`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod estop;
mod kill;
mod noise;
mod refusals;
mod support;
mod timescale;
mod timing;
mod unplug;
