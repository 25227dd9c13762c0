#!/usr/bin/env bash
# Model-based (generic models, θ) leave-one-style-out accuracy on bandai-2 for a few
# warp/feature configurations × D_max × variance floor, one JSON line per run in $OUT.
# Each configuration is trained once on all clips (to get a model file holding its
# settings); `eval --model … --hold-out-column style` then retrains it on every fold
# without the held-out style, with the --train-set overrides.
#
#   tools/eval_model_study.sh            # then: python3 tools/eval_table.py --model study-model.jsonl
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${DATA:-../shared/data/bandai-2}
OUT=${OUT:-study-model.jsonl}
MODELS=${MODELS:-target/study/models}
BIN=target/release/motionwarp
[ -f "$DATA/labels.csv" ] || { echo "no $DATA/labels.csv: the study needs the real clips" >&2; exit 1; }
[ -n "${NO_BUILD:-}" ] || cargo build --release --quiet
mkdir -p "$MODELS"

configs=(
    "quaternion dependent vddtw-sum 4"
    "quaternion dependent dtw 4"
    "quaternion dependent dtw 8"
    "expmap dependent vddtw-sum 4"
    "euler dependent vddtw 4"
)
for c in "${configs[@]}"; do
    read -r rot mode measure band <<<"$c"
    model="$MODELS/$rot-$mode-$measure-$band.json"
    nice -n 5 "$BIN" train --labels "$DATA/labels.csv" --label-column content --rotation "$rot" \
        --mode "$mode" --measure "$measure" --band "$band" --out "$model" "$DATA" >/dev/null
    for dmax in auto 1e9; do
        for floor in default 30 100 300; do
            set --
            [ "$dmax" = auto ] || set -- "$@" --train-set "dmax=$dmax"
            [ "$floor" = default ] || set -- "$@" --train-set "variance_floor=$floor"
            nice -n 5 "$BIN" eval --model "$model" --labels "$DATA/labels.csv" --label-column content --hold-out-column style \
                --json "$@" "$DATA" >>"$OUT"
            tail -n 1 "$OUT" | cut -c1-160
        done
    done
done

# Larger floors and looser gates on the first configuration.
model="$MODELS/quaternion-dependent-vddtw-sum-4.json"
for extra in "variance_floor=1000" "variance_floor=10000" "dmax=1e9 variance_floor=1000" \
    "variance_floor=1000 cost_margin=3 score_margin=4" "dmax=1e9 variance_floor=100 cost_margin=3 score_margin=4"; do
    set --
    for o in $extra; do set -- "$@" --train-set "$o"; done
    nice -n 5 "$BIN" eval --model "$model" --labels "$DATA/labels.csv" --label-column content --hold-out-column style \
        --json "$@" "$DATA" >>"$OUT"
    tail -n 1 "$OUT" | cut -c1-160
done
