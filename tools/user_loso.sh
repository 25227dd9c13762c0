#!/usr/bin/env bash
# Leave-one-style-out as a user meets it: for each style S, `motionwarp train` with the
# given flags (default: none beyond the label column) on the clips of the other styles,
# then `motionwarp eval --model` on S's clips alone. Nothing of S is seen before it is
# scored. Usage:
#   tools/user_loso.sh DATA_DIR [TRAIN FLAGS...]
# with DATA_DIR holding the clips and labels.csv (`file,content,style,...`).
# Env: MW (the binary, default target/release/motionwarp), OUT (scratch folder),
#      STYLES (space-separated subset of styles to hold out; default all).
set -euo pipefail
data=$(cd "$1" && pwd); shift
mw=${MW:-target/release/motionwarp}
out=${OUT:-$(mktemp -d)}
mkdir -p "$out"
styles=${STYLES:-$(tail -n +2 "$data/labels.csv" | cut -d, -f3 | sort -u | tr '\n' ' ')}
header=$(head -1 "$data/labels.csv")
total=0; right=0
for s in $styles; do
  d="$out/$s"; rm -rf "$d"; mkdir -p "$d/train" "$d/test"
  echo "$header" > "$d/train/labels.csv"; echo "$header" > "$d/test/labels.csv"
  tail -n +2 "$data/labels.csv" | while IFS= read -r row; do
    f=${row%%,*}; st=$(echo "$row" | cut -d, -f3)
    if [ "$st" = "$s" ]; then side=test; else side=train; fi
    ln -s "$data/$f" "$d/$side/$f"; echo "$row" >> "$d/$side/labels.csv"
  done
  "$mw" train "$d/train" --labels "$d/train/labels.csv" --label-column content \
      --out "$d/model.json" "$@" > "$d/train.log" 2>&1
  "$mw" eval --model "$d/model.json" --labels "$d/test/labels.csv" --label-column content \
      --json "$d/test" > "$d/eval.json" 2> "$d/eval.log"
  python3 - "$d/eval.json" "$s" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
def find(o, k):
    if isinstance(o, dict):
        if k in o: return o[k]
        for v in o.values():
            x = find(v, k)
            if x is not None: return x
    return None
print(sys.argv[2], "accuracy", find(r, "accuracy"), "closed set", find(r, "closed_set_accuracy"),
      "nearest prototype", find(r, "nearest_prototype_accuracy"))
PY
done
