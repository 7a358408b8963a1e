//! The multi-process tests of the vision pipeline: cameras rendering,
//! detecting and encoding at their frame rate, the triangulator, the
//! calibration procedure, the live view streaming them, and the README's
//! main job (the arm moved where the cameras say). They need the CPU to
//! keep that rate, so they have their own test binary (cargo runs binaries
//! one after another) and take turns inside it ([`alone`]).
//! Run one with `cargo test -p paul-integration --test vision pose`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::sync::{Mutex, MutexGuard};

mod calibrate;
mod camera;
mod main_job;
mod moved;
mod pose;
mod python_client;
mod unseen;
mod viz;

/// The machine to this test alone among the vision tests, until dropped.
fn alone() -> MutexGuard<'static, ()> {
    static TURN: Mutex<()> = Mutex::new(());
    TURN.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}
