#!/bin/sh
# Every cargo-fuzz target of fuzz/ for SECONDS each (default 600), one after another, seeded
# from tests/corpus/<kind>: what a nightly scheduler runs. A crash stops the run with
# libFuzzer's exit code and leaves its input in fuzz/artifacts/<target>/; add it to
# tests/corpus/<kind>/ with a regression test (docs/daemon.md, "Fuzzing").
#
#     cargo install cargo-fuzz
#     tools/fuzz.sh [SECONDS]
#
# cargo-fuzz needs a nightly toolchain (`rustup toolchain install nightly`); it builds with
# AddressSanitizer. Without one, FUZZ_STABLE=1 lets the stable rustc take cargo-fuzz's
# flags (RUSTC_BOOTSTRAP=1) and builds without a sanitizer (AddressSanitizer wants the
# nightly std): panics and aborts are still found, memory errors only where they crash.
set -eu
seconds=${1:-600}
cd "$(dirname "$0")/../fuzz"
if [ -n "${FUZZ_STABLE:-}" ]; then
    run() { RUSTC_BOOTSTRAP=1 cargo fuzz run -s none "$@"; }
else
    run() { cargo +nightly fuzz run "$@"; }
fi
for pair in osc_decode:osc daemon_datagram:osc bvh_read:bvh model_load:model; do
    target=${pair%%:*}
    kind=${pair#*:}
    # Inputs that found new coverage accumulate in corpus/<target> (git-ignored); the seeds
    # are read, not written.
    mkdir -p "corpus/$target"
    echo "== $target (${seconds} s, seeds tests/corpus/$kind)"
    run "$target" "corpus/$target" "../tests/corpus/$kind" -- \
        -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10
done
