#!/usr/bin/env bash
# The real-data study behind the defaults: leave-one-style-out 1-NN accuracy on
# ../shared/data/bandai-2 over measure × band × mode × representation (and a few
# follow-ups), one JSON line per configuration appended to $OUT.
#
#   tools/eval_study.sh [grid|followup|fullrate|all]   # default: all
#   python3 tools/eval_table.py study.jsonl      # markdown tables
#
# Bands are in frames after --downsample (2 by default: 15 fps, so band 8 = 16
# frames at 30 fps). Runs nice'd; the full grid is ~150 runs of ~10-20 s on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-../shared/data/bandai-2}
OUT=${OUT:-study.jsonl}
DS=${DS:-2}
BIN=target/release/motionwarp
[ -f "$DATA/labels.csv" ] || { echo "no $DATA/labels.csv: the study needs the real clips" >&2; exit 1; }
[ -n "${NO_BUILD:-}" ] || cargo build --release --quiet

run() {
    # Skip configurations already measured (the study can be resumed).
    local key="$*"
    if [ -f "$OUT.done" ] && grep -qxF -- "$key" "$OUT.done"; then return; fi
    nice -n 5 "$BIN" eval --knn --labels "$DATA/labels.csv" --label-column content --hold-out-column style \
        --json "$@" "$DATA" >>"$OUT"
    echo "$key" >>"$OUT.done"
    tail -n 1 "$OUT" | cut -c1-200
}

grid() {
    # Band 16 (32 frames at 30 fps) lost to narrower bands everywhere it was run
    # and costs the most, so the full grid stops at 8; expmap gets the dependent mode.
    for rot in quaternion euler expmap; do
        for mode in dependent per-joint independent; do
            [ "$rot" = expmap ] && [ "$mode" != dependent ] && continue
            for measure in dtw ddtw vddtw vddtw-sum; do
                for band in 2 4 8; do
                    run --rotation "$rot" --mode "$mode" --measure "$measure" --band "$band" \
                        --norm length --downsample "$DS"
                done
            done
        done
    done
}

followup() {
    # Cost normalisation, full frame rate, heading and root position, wrapped angles,
    # for the dtw/vddtw-sum dependent family.
    for measure in dtw vddtw-sum; do
        for rot in quaternion euler; do
            run --rotation "$rot" --mode dependent --measure "$measure" --band 8 --norm none --downsample "$DS"
        done
        run --rotation quaternion --mode dependent --measure "$measure" --band 16 --norm length --downsample 1
        for heading in first-frame remove; do
            run --rotation quaternion --heading "$heading" --mode dependent --measure "$measure" --band 8 \
                --norm length --downsample "$DS"
        done
        run --rotation quaternion --root-position auto --heading first-frame --mode dependent --measure "$measure" \
            --band 8 --norm length --downsample "$DS"
        run --rotation wrapped --mode dependent --measure "$measure" --band 8 --norm length --downsample "$DS"
        run --rotation quaternion --keep-constant --mode dependent --measure "$measure" --band 8 \
            --norm length --downsample "$DS"
    done
    # Narrower bands (0: the straight diagonal, a linear time normalisation).
    for band in 0 1; do
        run --rotation quaternion --mode dependent --measure dtw --band "$band" --norm length --downsample "$DS"
    done
    # Per-curve normalisation: plain z-normalisation (floor 0) vs floored, per curve / per joint.
    for rot in quaternion euler; do
        for floor in 0 0.1 0.5; do
            run --rotation "$rot" --weights std --std-floor "$floor" --mode dependent --measure dtw --band 4 \
                --norm length --downsample "$DS"
        done
        run --rotation "$rot" --weights joint-std --std-floor 0.1 --mode dependent --measure dtw --band 4 \
            --norm length --downsample "$DS"
    done
}

fullrate() {
    # The chosen family at the full 30 fps (band in 30 fps frames), to check that
    # downsampling did not decide the ranking.
    for measure in vddtw-sum dtw; do
        for band in 2 4 8; do
            run --rotation quaternion --mode dependent --measure "$measure" --band "$band" --norm length --downsample 1
        done
    done
}

case "${1:-all}" in
    grid) grid ;;
    followup) followup ;;
    fullrate) fullrate ;;
    all) grid; followup; fullrate ;;
    *) echo "usage: $0 [grid|followup|fullrate|all]" >&2; exit 2 ;;
esac
