#!/usr/bin/env bash
# The one test command: installs what the checks need, then runs every check.
# In CI (CI=true) a missing tool is an error; elsewhere a step that cannot run
# is skipped with the reason printed.
set -euo pipefail
cd "$(dirname "$0")/.."

ci="${CI:-false}"

# Every step prints its wall time and the CPU time of its processes when
# the next begins, and the run ends (passing or not) with a table of them:
# where the gate's minutes go. CPU time changes less than wall time when
# the machine is shared.
now_ms() { local t=${EPOCHREALTIME/[.,]/}; echo $((t / 1000)); }
# cpu_ms: user + system time of the finished child processes, in ms (the
# second line of `times`, as `1m2.345s 0m6.789s`). Set, not printed:
# `times` in a $(...) subshell would count only that subshell's children.
read_cpu() {
    local f u s
    f=$(mktemp)
    times >"$f"
    read -r u s < <(tail -n 1 "$f")
    rm -f "$f"
    cpu_ms=$(($(times_ms "$u") + $(times_ms "$s")))
}
times_ms() {
    local m=${1%%m*} rest=${1#*m}
    rest=${rest%s}
    local sec=${rest%%.*} frac="${rest#*.}000"
    echo $((m * 60000 + 10#$sec * 1000 + 10#${frac:0:3}))
}
secs() { printf '%d.%d' $(($1 / 1000)) $(($1 % 1000 / 100)); }
gate_start=$(now_ms)
step_name="" step_start=$gate_start step_cpu=0
step_names=() step_ms=() step_cpu_ms=()
end_step() {
    [ -n "$step_name" ] || return 0
    read_cpu
    local ms=$(($(now_ms) - step_start)) cpu=$((cpu_ms - step_cpu))
    step_names+=("$step_name") step_ms+=("$ms") step_cpu_ms+=("$cpu")
    printf -- '-- %s: %s s (CPU %s s)\n' "$step_name" "$(secs "$ms")" "$(secs "$cpu")"
    step_name=""
}
step() {
    end_step
    read_cpu
    step_name="$*" step_start=$(now_ms) step_cpu=$cpu_ms
    printf '\n== %s\n' "$*"
}
summary() {
    local status=$?
    end_step
    local total=$(($(now_ms) - gate_start)) i
    read_cpu
    printf '\n%8s %8s  %s\n' "wall s" "CPU s" "step"
    for i in "${!step_names[@]}"; do
        printf '%8s %8s  %s\n' "$(secs "${step_ms[i]}")" "$(secs "${step_cpu_ms[i]}")" "${step_names[i]}"
    done
    printf '%8s %8s  %s\n' "$(secs "$total")" "$(secs "$cpu_ms")" \
        "total ($([ "$status" = 0 ] && echo passed || echo "FAILED, exit $status"))"
}
trap summary EXIT
missing() {
    if [ "$ci" = "true" ]; then
        echo "error: $1 (required in CI)" >&2
        exit 1
    fi
    echo "skipped: $1"
}

# A fresh clone builds everything once: the caches of incremental
# compilation would cost time and never be used.
if [ "$ci" = "true" ]; then export CARGO_INCREMENTAL=0; fi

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

step "cargo clippy --workspace --all-targets, with the peers (warnings denied)"
cargo clippy --workspace --all-targets "${features[@]}" -- -D warnings
step "cargo clippy -p infeat-sim --all-targets, without the peers, as a default build has it"
cargo clippy -p infeat-sim --all-targets -- -D warnings

have_thumb=false
rustup target list --installed 2>/dev/null | grep -q thumbv7em-none-eabihf && have_thumb=true
# The firmware builds in its own target directory, firmware-example/target,
# whatever CARGO_TARGET_DIR says: the HIL tests build it there too (as a
# no-op once it is fresh), so it is built once, not twice.
firmware_cargo() { (cd firmware-example && env -u CARGO_TARGET_DIR -u RUSTFLAGS cargo "$@"); }
step "firmware: fmt and clippy (warnings denied)"
if $have_thumb; then
    firmware_cargo fmt -- --check
    firmware_cargo clippy --release -- -D warnings
    # And the QEMU test build (semihosting, fault injection).
    firmware_cargo clippy --release --features qemu -- -D warnings
else
    missing "target thumbv7em-none-eabihf is not installed: cannot check the firmware"
fi
step "firmware: release build"
if $have_thumb; then
    firmware_cargo build --release
else
    missing "target thumbv7em-none-eabihf is not installed: cannot build the firmware"
fi
step "firmware: link-time panic freedom"
if $have_thumb; then
    # With this feature the panic handler calls a symbol defined nowhere,
    # so each binary — the whole firmware, the control step, the parsers,
    # the decoders — links only if no panic path is reachable in it
    # (docs/CAPACITIES.md).
    firmware_cargo build --release --features panic-never
else
    missing "target thumbv7em-none-eabihf is not installed: cannot link the firmware"
fi

step "host tests (with a short HIL course in QEMU and over TCP)"
cargo test --workspace "${features[@]}"

step "docs build without broken links"
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps "${features[@]}"

step "core builds for thumbv7em-none-eabihf without std or alloc"
if $have_thumb; then
    # Whether it builds is the check, so the dependencies are not optimised.
    cargo build -p infeat --no-default-features --target thumbv7em-none-eabihf \
        --config 'profile.dev.package."*".opt-level = 0'
else
    missing "target thumbv7em-none-eabihf is not installed"
fi

end_step
printf '\nall checks passed\n'
