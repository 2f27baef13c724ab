#!/usr/bin/env bash
# Runs every cargo-fuzz target in turn, one fuzzer at a time (one process,
# one core), each for SECONDS (default 600), on its committed corpus
# fuzz/corpus/<target>/ (new inputs are added there; minimise afterwards
# with `cargo +nightly fuzz cmin <target>`). Crashes go to
# fuzz/artifacts/<target>/; each run's log to $FUZZ_LOGS (default
# /tmp/fuzz-logs)/<target>.log, whose last lines are libFuzzer's final
# stats.
#
#   scripts/fuzz.sh [SECONDS] [TARGET...]
#
# FUZZ_KEEP_GOING=1 runs libFuzzer's fork mode with one worker
# (-fork=1 -ignore_crashes=1 ...): still one fuzzing process at a time, but a
# crash is saved and the run goes on for its whole time instead of ending.
#
# Needs a nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -euo pipefail

secs="${1:-600}"
shift || true
root="$(cd "$(dirname "$0")/.." && pwd)"
logs="${FUZZ_LOGS:-/tmp/fuzz-logs}"
mkdir -p "$logs"
cd "$root/fuzz"

if [ "$#" -gt 0 ]; then
    targets=("$@")
else
    mapfile -t targets < <(cargo +nightly fuzz list)
fi

cargo +nightly fuzz build -O
extra=()
if [ "${FUZZ_KEEP_GOING:-0}" = "1" ]; then
    extra=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1)
fi
failed=()
for t in "${targets[@]}"; do
    echo "== $t: ${secs} s, log $logs/$t.log"
    mkdir -p "corpus/$t" "artifacts/$t"
    found=$(ls "artifacts/$t" | wc -l)
    if cargo +nightly fuzz run -O "$t" "corpus/$t" -- \
        -max_total_time="$secs" -print_final_stats=1 "${extra[@]}" >"$logs/$t.log" 2>&1; then
        grep -E '^#[0-9]+' "$logs/$t.log" | tail -n 1 || true
        grep -E '^stat::' "$logs/$t.log" || true
        if [ "$(ls "artifacts/$t" | wc -l)" -gt "$found" ]; then
            echo "!! $t saved new failing inputs in fuzz/artifacts/$t/"
            failed+=("$t")
        fi
    else
        echo "!! $t failed: see $logs/$t.log and fuzz/artifacts/$t/"
        failed+=("$t")
    fi
done
if [ "${#failed[@]}" -gt 0 ]; then
    echo "failed: ${failed[*]}"
    exit 1
fi
