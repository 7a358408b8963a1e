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
echo "== cargo fmt --check"
cargo fmt --all --check
echo "== build (binaries are needed by the multi-process tests)"
cargo build --workspace --bins --locked
echo "== cargo clippy"
cargo clippy --workspace --all-targets --locked -- -D warnings
echo "== the contract alone (paul-common without zenoh, tokio or mcap)"
cargo check -p paul-common --no-default-features --locked
echo "== cargo test"
cargo test --workspace --locked --no-fail-fast
if [ -f firmware/due/Cargo.toml ]; then
  echo "== firmware: Arduino Due (thumbv7m-none-eabi)"
  (cd firmware/due && cargo build --release --locked)
fi
echo "== test suite finished in $(( $(date +%s) - start )) s; target directory: $(du -sh "${CARGO_TARGET_DIR:-target}" | cut -f1)"
