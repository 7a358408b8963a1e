#!/usr/bin/env bash
# The main job: bring up the simulated PAUL rig on this machine and print its
# status; Ctrl-C stops every service. Extra arguments go to `paulctl up`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build --workspace --bins --release
exec target/release/paulctl up --config deploy/sim.toml "$@"
