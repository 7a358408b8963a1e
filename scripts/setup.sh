#!/usr/bin/env bash
# Installs what building and testing the PAUL rig software needs, when it is
# missing, on a Debian machine (as root, or with sudo): the C libraries behind
# the Rust crates, the thumbv7m target for the bench firmware, the zenohd
# router (cargo install, pinned), the Python MCAP reader the tests use as
# an independent check, and the Python zenoh client of the examples. Safe
# to run again.
#
# `setup.sh --main-job` installs only what building and running the rig on
# one machine needs (scripts/run-sim.sh): no router, no firmware target, no
# test tools.
set -euo pipefail
main_job=""
if [ "${1:-}" = "--main-job" ]; then main_job=1; fi

APT_PACKAGES=(
  build-essential pkg-config   # C toolchain for -sys crates
  libudev-dev                  # serial port enumeration (serialport)
  clang libclang-dev           # bindings generation (opencv crate)
  libopencv-dev                # OpenCV, for the camera and triangulator services
  socat                        # named pseudo-terminals for manual bench tests
  systemd                      # systemd-analyze, which checks the shipped units
  fonts-dejavu-core            # DejaVuSans.ttf, the font of the experiment report plots
  iproute2                     # ip netns, veth, bridges: the multi-host test's hosts
  openssl                      # deploy/zenoh/make-certs.sh, the router's TLS certificates
)
# What the main job needs of them: building the services, the report's font.
MAIN_JOB_PACKAGES=(build-essential pkg-config libudev-dev clang libclang-dev libopencv-dev fonts-dejavu-core)
if [ -n "$main_job" ]; then APT_PACKAGES=("${MAIN_JOB_PACKAGES[@]}"); fi

# The rig's zenoh router, the same version as the zenoh crate (Cargo.lock).
ZENOHD_VERSION=1.10.2

as_root() {
  if [ "$(id -u)" -eq 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else
    echo "setup: need root to run: $*" >&2; exit 1; fi
}

missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing ${missing[*]}"
  as_root apt-get update -qq
  as_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
  echo "setup: cargo not found: install Rust with rustup first" >&2; exit 1
fi
if [ -n "$main_job" ]; then
  echo "setup: ok (the main job's part)"
  exit 0
fi
if command -v rustup >/dev/null && ! rustup target list --installed | grep -qx thumbv7m-none-eabi; then
  echo "setup: adding the thumbv7m-none-eabi target (bench firmware)"
  rustup target add thumbv7m-none-eabi
fi
for comp in rustfmt clippy; do
  if command -v rustup >/dev/null && ! rustup component list --installed | grep -q "^$comp"; then
    rustup component add "$comp"
  fi
done

zenohd_bin="$(command -v zenohd || echo "${CARGO_HOME:-$HOME/.cargo}/bin/zenohd")"
if ! "$zenohd_bin" --version 2>/dev/null | grep -q "$ZENOHD_VERSION"; then
  echo "setup: installing zenohd $ZENOHD_VERSION, the rig's router (a release build: several minutes)"
  cargo install --locked --quiet zenohd --version "$ZENOHD_VERSION"
fi

if ! python3 -c 'import mcap' 2>/dev/null; then
  echo "setup: installing the Python mcap reader"
  python3 -m pip install -q mcap 2>/dev/null || python3 -m pip install -q --break-system-packages mcap
fi
if ! python3 -c 'import websockets' 2>/dev/null; then
  echo "setup: installing the Python websockets client (the Foxglove viewer's test client)"
  python3 -m pip install -q websockets 2>/dev/null || python3 -m pip install -q --break-system-packages websockets
fi
if ! python3 -c 'import jsonschema' 2>/dev/null; then
  echo "setup: installing the Python jsonschema validator (the recordings' schemas' test)"
  python3 -m pip install -q jsonschema 2>/dev/null || python3 -m pip install -q --break-system-packages jsonschema
fi
# The rig's zenoh client for Python, the version of the zenoh crate: the
# examples in examples/python (a lab's own scripts) and their test.
if ! python3 -c 'import importlib.metadata as m, sys; sys.exit(m.version("eclipse-zenoh") != "1.10.2")' 2>/dev/null; then
  echo "setup: installing the Python zenoh client (eclipse-zenoh 1.10.2)"
  python3 -m pip install -q eclipse-zenoh==1.10.2 2>/dev/null \
    || python3 -m pip install -q --break-system-packages eclipse-zenoh==1.10.2
fi
echo "setup: ok"
