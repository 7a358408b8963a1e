#!/usr/bin/env bash
# The whole test suite of the PAUL rig software: set-up, format and lint
# checks, every unit, property and multi-process test, and the bench firmware
# build for the Arduino Due. Run from anywhere; exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

# No incremental caches in a one-off build: they double the target directory.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

start=$(date +%s)
# Each phase's heading says how long the suite has run so far.
phase() { echo "== [$(( $(date +%s) - start )) s] $*"; }
phase "cargo fmt --check"
cargo fmt --all --check
# Clippy lints every workspace crate while it compiles: its driver is
# rustc with the lints, so one build gives both the binaries and the lint
# verdict of `cargo clippy --workspace --all-targets -- -D warnings`, where a
# separate `cargo clippy` would compile every dependency a second time (in
# check mode). Dependencies are built by plain rustc either way.
export RUSTC_WORKSPACE_WRAPPER="$(rustc --print sysroot)/bin/clippy-driver"
export CLIPPY_ARGS="-D__CLIPPY_HACKERY__warnings__CLIPPY_HACKERY__"
phase "build every target, linted as it compiles (clippy -D warnings); the binaries serve the multi-process tests"
cargo build --workspace --all-targets --locked
phase "the contract alone (paul-common without zenoh, tokio or mcap)"
cargo check -p paul-common --no-default-features --locked
phase "cargo test"
cargo test --workspace --locked --no-fail-fast
if [ -f firmware/due/Cargo.toml ]; then
  phase "firmware: Arduino Due (thumbv7m-none-eabi)"
  (cd firmware/due && env -u RUSTC_WORKSPACE_WRAPPER -u CLIPPY_ARGS cargo build --release --locked)
fi
echo "== test suite finished in $(( $(date +%s) - start )) s; target directory: $(du -sh "${CARGO_TARGET_DIR:-target}" | cut -f1)"
