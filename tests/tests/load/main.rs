//! The tests that load the machine on purpose (processes spinning beside the
//! rig, to show the heartbeat holds), in a test binary of their own: cargo
//! runs test binaries one after another, so their load never starves the rig
//! of another test, and within this binary they take turns ([`alone`]).
//! Run them with `cargo test -p paul-integration --test load`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod heartbeat;

/// Held for the whole of a test here: one at a time, whatever the test
/// threads.
pub fn alone() -> std::sync::MutexGuard<'static, ()> {
    static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    ONE.lock().unwrap_or_else(|e| e.into_inner())
}
