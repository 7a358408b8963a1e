//! The simulated arm as a library: determinism for a seed and the paper's
//! phenomena as numbers, one module each in one test binary. Print the
//! figures with `cargo test -p paul-sim --test arm phenomena -- --nocapture`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod determinism;
mod phenomena;
