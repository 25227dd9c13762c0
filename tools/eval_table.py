#!/usr/bin/env python3
"""Markdown tables from tools/eval_study.sh output (one JSON object per line).

    python3 tools/eval_table.py study.jsonl [more.jsonl ...]

Prints, per rotation representation, leave-one-style-out 1-NN accuracy as
(mode, measure) rows × band columns (pooled over the 5 folds), then every run that
differs from the grid settings (normalisation, heading, weights, ...) as a list.
"""
import json
import sys
from collections import OrderedDict

rows = []
for path in sys.argv[1:]:
    with open(path) as f:
        rows += [json.loads(l) for l in f if l.strip().startswith("{")]

models = [r for r in rows if r.get("method") == "model"]
rows = [r for r in rows if r.get("method") != "model"]
if models:
    print("\n**model-based** (generic models, θ), leave-one-style-out; bands in 30 fps frames\n")
    print("| rotation | mode | measure | band | D_max | variance floor | clusters/fold | accuracy (open set) | rejected | closed-set accuracy | nearest prototype | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in models:
        ts = dict(t.split("=", 1) for t in r.get("train_set", []))
        cl = sorted(r["clusters"].values())
        gates = " (cost_margin 3, score_margin 4)" if "cost_margin" in ts else ""
        print(f"| {r['rotation']} | {r['mode']} | {r['measure']} | {r['band']} | {ts.get('dmax', 'auto')} | "
              f"{ts.get('variance_floor', 'default')}{gates} | {cl[0]}–{cl[-1]} | {r['accuracy']:.3f} | {r['rejected']} | "
              f"{r['closed_set_accuracy']:.3f} | "
              + (f"{r['nearest_prototype_accuracy']:.3f}" if "nearest_prototype_accuracy" in r else "")
              + f" | {r['seconds']:.0f} |")
if not rows:
    sys.exit(0)

GRID = dict(norm="Length", heading="Absolute", root_position=False, weights="None", downsample=2)


def is_grid(r):
    return all(r.get(k, GRID[k]) == v for k, v in GRID.items()) and r.get("keep_constant", False) is False


grid = [r for r in rows if is_grid(r) and r["rotation"] in ("euler", "quaternion", "expmap")]
bands = sorted({r["band"] for r in grid})
for rot in OrderedDict.fromkeys(r["rotation"] for r in grid):
    sub = [r for r in grid if r["rotation"] == rot]
    print(f"\n**{rot}** ({sub[0]['curves']} curves), leave-one-style-out 1-NN accuracy, band in frames at 15 fps\n")
    print("| mode | measure | " + " | ".join(f"K={b}" for b in bands) + " |")
    print("|---|---|" + "---|" * len(bands))
    for mode in ("dependent", "per-joint", "independent"):
        for measure in ("dtw", "ddtw", "vddtw", "vddtw-sum"):
            cells = []
            for b in bands:
                hit = [r for r in sub if r["mode"] == mode and r["measure"] == measure and r["band"] == b]
                cells.append(f"{hit[-1]['accuracy']:.3f}" if hit else "")
            if any(cells):
                print(f"| {mode} | {measure} | " + " | ".join(cells) + " |")

best = sorted(grid, key=lambda r: -r["accuracy"])[:8]
print("\n**best grid configurations** (accuracy, per-fold accuracy, seconds per run)\n")
print("| rotation | mode | measure | band | accuracy | active | elderly | exhausted | feminine | normal | s |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for r in best:
    f = r["folds"]
    print(f"| {r['rotation']} | {r['mode']} | {r['measure']} | {r['band']} | {r['accuracy']:.3f} | "
          + " | ".join(f"{f[k]:.3f}" for k in ("active", "elderly", "exhausted", "feminine", "normal"))
          + f" | {r['seconds']:.0f} |")

extra = [r for r in rows if r not in grid]
if extra:
    print("\n**follow-ups** (all dependent unless noted)\n")
    print("| rotation | mode | measure | band | downsample | norm | heading | root pos. | constant joints | weights (floor) | accuracy | s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in extra:
        w = r.get("weights", "None")
        if w != "None":
            w += f" ({r.get('std_floor', 0):g})"
        print(f"| {r['rotation']} | {r['mode']} | {r['measure']} | {r['band']} | {r['downsample']} | {r['norm']} | "
              f"{r['heading']} | {r['root_position']} | {'kept' if r.get('keep_constant') else 'dropped'} | {w} | {r['accuracy']:.3f} | {r['seconds']:.0f} |")
