//! The simulated arm as a library: determinism for a seed and the paper's
//! phenomena as numbers, one module each in one test binary. Print the
//! figures with `cargo test -p paul-sim --test arm phenomena -- --nocapture`.

mod determinism;
mod phenomena;
