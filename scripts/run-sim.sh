#!/usr/bin/env bash
# The main job: bring up the simulated PAUL rig on this machine, run the
# paper's inverse-kinematics plane experiment open and closed loop through
# the cameras and a short path, print the results and where the report is,
# then leave the rig running for `paulctl move` (Ctrl-C stops every service).
#
# Environment (all optional): PAUL_BIN (a folder of built binaries: skips the
# set-up and the release build), PAUL_CONFIG (rig file, default
# deploy/sim.toml), PAUL_REPORT (report folder, default reports/main-job),
# PAUL_POINTS (plane points, default 5), PAUL_EXIT=1 (stop the rig at the end
# instead of leaving it running).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${PAUL_BIN:-}" ]; then
  bash scripts/setup.sh --main-job
  cargo build --workspace --bins --release
  PAUL_BIN=target/release
fi
config="${PAUL_CONFIG:-deploy/sim.toml}"
report="${PAUL_REPORT:-reports/main-job}"
case "$report" in /*) ;; *) report="$(pwd)/$report" ;; esac
points="${PAUL_POINTS:-5}"
paulctl="$PAUL_BIN/paulctl"
mkdir -p "$report"
started=$(date +%s)

"$paulctl" up --config "$config" --bin-dir "$PAUL_BIN" >"$report/rig.log" 2>&1 &
up=$!
stop_rig() { kill -INT "$up" 2>/dev/null || true; wait "$up" 2>/dev/null || true; }
trap stop_rig EXIT
trap 'exit 130' INT TERM
echo "== starting the simulated rig (service logs: $report/rig.log)"
for _ in $(seq 1 240); do
  grep -q "^rig .* up in" "$report/rig.log" && break
  if ! kill -0 "$up" 2>/dev/null; then cat "$report/rig.log"; echo "the rig did not start" >&2; exit 1; fi
  sleep 0.25
done
grep -q "^rig .* up in" "$report/rig.log" || { cat "$report/rig.log"; echo "the rig did not come up within 60 s" >&2; exit 1; }

# The run recorded (truth, poses, valve states): open it in Foxglove.
"$paulctl" record start --config "$config" -o "$report/run.mcap" \
  paul/sim/truth paul/beacon/pose paul/valves/state >/dev/null
echo "== ik-plane: $points points on a plane below the arm, tip parallel, open then closed loop"
"$paulctl" experiment --config "$config" --out "$report/ik-plane" \
  ik-plane --points "$points" --condition parallel
echo "== a short path (deploy/paths/demo.csv), without returning to zero"
# A point the cameras cannot see is reported (stopped) and the job goes on.
"$paulctl" path --config "$config" deploy/paths/demo.csv --out "$report/path.json" \
  | grep -E "^(point|path|  step|  target|  stopped)" || true
"$paulctl" record stop --config "$config" >/dev/null
echo "== main job done in $(( $(date +%s) - started )) s; report: $report/ik-plane/report.md, path: $report/path.json, recording: $report/run.mcap"

if [ -n "${PAUL_EXIT:-}" ]; then exit 0; fi
echo "The rig is still running. Try, in another terminal:"
echo "    $paulctl move --config $config --position 20,-30,-375 --closed-loop"
echo "Ctrl-C stops every service."
wait "$up"
