#!/usr/bin/env bash
# The one test command: installs what the checks need, then runs every check.
# In CI (CI=true) a missing tool is an error; elsewhere a step that cannot run
# is skipped with the reason printed.
set -euo pipefail
cd "$(dirname "$0")/.."

ci="${CI:-false}"
step() { printf '\n== %s\n' "$*"; }
missing() {
    if [ "$ci" = "true" ]; then
        echo "error: $1 (required in CI)" >&2
        exit 1
    fi
    echo "skipped: $1"
}

step "toolchain"
if command -v rustup >/dev/null 2>&1; then
    rustup component add rustfmt clippy >/dev/null 2>&1 || true
    rustup target add thumbv7em-none-eabihf >/dev/null 2>&1 || missing "rustup could not add thumbv7em-none-eabihf"
else
    missing "rustup not found: cannot add thumbv7em-none-eabihf"
fi
need_apt=()
command -v cmake >/dev/null 2>&1 || need_apt+=(cmake)
command -v qemu-system-arm >/dev/null 2>&1 || need_apt+=(qemu-system-arm)
if [ ${#need_apt[@]} -gt 0 ]; then
    if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${need_apt[@]}" >/dev/null \
            || missing "apt-get could not install ${need_apt[*]}"
    else
        missing "not root or no apt-get: cannot install ${need_apt[*]}"
    fi
fi
command -v cmake >/dev/null 2>&1 || missing "cmake not found (OSQP, a peer of bench qp under infeat-sim's \`peers\` feature, needs it)"
command -v qemu-system-arm >/dev/null 2>&1 || missing "qemu-system-arm not found (the HIL test runs the firmware in it)"
# The CAN check decodes the Rust encoder's frames with cantools; the QP
# peer check solves the benchmark's problems with DAQP (numpy with it); the
# MCAP checks read our files with mcap + mcap-ros2-support and rosbags, and
# write bags with rosbags.
if command -v python3 >/dev/null 2>&1; then
    python3 -c "import cantools, daqp, numpy, mcap, mcap_ros2, rosbags" 2>/dev/null \
        || python3 -m pip install --quiet --disable-pip-version-check cantools daqp numpy mcap mcap-ros2-support rosbags >/dev/null 2>&1 \
        || missing "pip could not install cantools, daqp, numpy, mcap, mcap-ros2-support and rosbags"
    python3 -c "import cantools" 2>/dev/null || missing "the Python package cantools is not importable"
    python3 -c "import daqp, numpy" 2>/dev/null || missing "the Python packages daqp and numpy are not importable"
    python3 -c "import mcap, mcap_ros2, rosbags" 2>/dev/null || missing "the Python packages mcap, mcap-ros2-support and rosbags are not importable"
else
    missing "python3 not found (the CAN check decodes with cantools, the QP peer check runs DAQP, the MCAP checks run mcap-ros2-support and rosbags)"
fi

step "cargo fmt --check"
cargo fmt --all -- --check

# The QP benchmark's peers (Clarabel, OSQP) are infeat-sim's `peers`
# feature; the checks and tests build with it, so `bench qp` in the tests
# runs them. Clippy, the tests and the docs take the same features, so the
# dependencies are resolved, and built, alike for all three.
features=(--features infeat-sim/peers)

step "cargo clippy (warnings denied)"
cargo clippy --workspace --all-targets "${features[@]}" -- -D warnings
# And without the peers, as a default build has it.
cargo clippy -p infeat-sim --all-targets -- -D warnings

step "firmware: fmt, clippy (warnings denied), release build, link-time panic freedom"
if rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
    (cd firmware-example && cargo fmt -- --check && cargo clippy --release -- -D warnings && cargo build --release)
    # Link-time panic freedom: with this feature the panic handler calls a
    # symbol defined nowhere, so each binary — the whole firmware, the
    # control step, the parsers, the decoders — links only if no panic path
    # is reachable in it (docs/CAPACITIES.md).
    (cd firmware-example && cargo build --release --features panic-never)
else
    missing "target thumbv7em-none-eabihf is not installed: cannot build the firmware"
fi

step "host tests (with a short HIL course in QEMU and over TCP)"
cargo test --workspace "${features[@]}"

step "docs build without broken links"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps "${features[@]}"

step "core builds for thumbv7em-none-eabihf without std or alloc"
if rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf; then
    cargo build -p infeat --no-default-features --target thumbv7em-none-eabihf
else
    missing "target thumbv7em-none-eabihf is not installed"
fi

step "all checks passed"
