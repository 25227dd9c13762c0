#!/usr/bin/env python3
"""Time dtaidistance's C DTW against motionwarp's kernel on identical workloads.

Workloads (issue 5, point 3), one core each:
  independent: 54 one-dimensional DTWs of 120 x 120 frames, dtaidistance window=12,
               against one `motionwarp bench warp --mode independent` warp of 54 curves;
  dependent:   one 54-dimensional dtw_ndim of 120 x 120 frames, window=12,
               against one `--mode dependent` warp of 54 curves.

Window semantics: dtaidistance's `window=w` keeps the cells with |i - j| < w (for equal
lengths), i.e. |i - j| <= w - 1, so window=12 is motionwarp's Sakoe-Chiba radius 11.
The script checks this on every run by counting the finite cells of dtaidistance's
`warping_paths` matrix against motionwarp's band cell count.

Both sides are timed in CPU seconds of the working thread (dtaidistance: the Python
process's CPU clock; motionwarp: the bench's own thread clock), the best of several
repeats, so other processes on a shared machine disturb the figures less. dtaidistance's
figure includes its Python call overhead (that is how it is used); the overhead alone is
printed too, and a "C only" ratio subtracts it.

Usage: python3 tools/dtaidistance_compare.py [--repeats N] [--json] [--binary PATH]...
Installs dtaidistance and numpy from PyPI into target/dtaidistance-venv on first use and
builds motionwarp in release mode. `--binary` times the given motionwarp binaries instead
(repeat it, e.g. an older build and this one, for before/after ratios from one run against
the same dtaidistance timings).
"""

import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV = os.path.join(ROOT, "target", "dtaidistance-venv")
VPY = os.path.join(VENV, "bin", "python")

FRAMES, CURVES, WINDOW = 120, 54, 12
RADIUS = WINDOW - 1  # see the module docstring


def ensure_venv():
    """Re-run this script inside a venv that has dtaidistance."""
    if os.path.realpath(sys.prefix) == os.path.realpath(VENV):
        return
    if not os.path.exists(VPY):
        print(f"creating {VENV} and installing dtaidistance from PyPI …", file=sys.stderr)
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
        subprocess.check_call([VPY, "-m", "pip", "install", "-q", "dtaidistance", "numpy"])
    os.execv(VPY, [VPY] + sys.argv)


def motionwarp_bin():
    subprocess.check_call(
        ["cargo", "build", "--release", "-q", "--bin", "motionwarp"], cwd=ROOT
    )
    return os.path.join(ROOT, "target", "release", "motionwarp")


def ours(binary, mode, measure, pairs, repeats):
    """Best CPU seconds per warp of 54 curves over `repeats` runs of the bench."""
    best = None
    for _ in range(repeats):
        out = subprocess.check_output(
            [binary, "bench", "warp", "--len", str(FRAMES), "--band", str(RADIUS),
             "--curves", str(CURVES), "--pairs", str(pairs), "--mode", mode,
             "--measure", measure, "--threads", "1", "--json"],
            cwd=ROOT,
        )
        r = json.loads(out)
        per = r.get("cpu_seconds", r["seconds"]) / pairs
        if best is None or per < best[0]:
            best = (per, r)
    return best


def best_cpu(fn, rounds, repeats):
    """Best CPU seconds per call of `fn` over `repeats` batches of `rounds` calls."""
    best = float("inf")
    for _ in range(repeats):
        t = time.process_time()
        for _ in range(rounds):
            fn()
        best = min(best, (time.process_time() - t) / rounds)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7, help="repeats; the best is kept")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--binary", action="append", default=[],
                    help="a motionwarp binary to time (repeatable; default: build this checkout)")
    args = ap.parse_args()
    ensure_venv()

    import numpy as np
    import dtaidistance
    from dtaidistance import dtw, dtw_ndim

    if not dtw.try_import_c():
        sys.exit("dtaidistance's C library is not available: the comparison needs use_c=True")
    binaries = [os.path.abspath(b) for b in args.binary] or [motionwarp_bin()]
    binary = binaries[0]

    rng = np.random.default_rng(1)
    walk = lambda: np.cumsum(rng.uniform(-3, 3, size=(FRAMES, CURVES)), axis=0) + rng.uniform(
        -90, 90, size=CURVES
    )
    a, b = walk(), walk()
    a1 = [np.ascontiguousarray(a[:, k]) for k in range(CURVES)]
    b1 = [np.ascontiguousarray(b[:, k]) for k in range(CURVES)]

    # Window semantics: finite cells of dtaidistance's matrix == our band's cells.
    _, paths = dtw.warping_paths(a1[0], b1[0], window=WINDOW, use_c=True)
    dtai_cells = int(np.isfinite(paths[1:, 1:]).sum())
    probe = json.loads(subprocess.check_output(
        [binary, "bench", "warp", "--len", str(FRAMES), "--band", str(RADIUS), "--curves", "1",
         "--pairs", "1", "--json"], cwd=ROOT))
    if probe["cells"] != dtai_cells:
        sys.exit(f"window mismatch: dtaidistance window={WINDOW} has {dtai_cells} cells, "
                 f"motionwarp radius {RADIUS} has {probe['cells']}")

    def independent():
        for x, y in zip(a1, b1):
            dtw.distance(x, y, window=WINDOW, use_c=True)

    def dependent():
        dtw_ndim.distance(a, b, window=WINDOW, use_c=True)

    tiny = (np.zeros(2), np.zeros(2))
    overhead = best_cpu(lambda: dtw.distance(*tiny, window=WINDOW, use_c=True), 2000, args.repeats)
    tiny_nd = (np.zeros((2, CURVES)), np.zeros((2, CURVES)))
    overhead_nd = best_cpu(
        lambda: dtw_ndim.distance(*tiny_nd, window=WINDOW, use_c=True), 2000, args.repeats
    )
    t_ind = best_cpu(independent, 40, args.repeats)
    t_dep = best_cpu(dependent, 40, args.repeats)

    rows = []
    for name, mode, t_dtai, calls, ovh in [
        ("54 x 1-D DTW vs independent", "independent", t_ind, CURVES, overhead),
        ("1 x 54-D dtw_ndim vs dependent", "dependent", t_dep, 1, overhead_nd),
    ]:
        for measure, binary in [(m, b) for m in ["dtw", "vddtw-sum"] for b in binaries]:
            per, r = ours(binary, mode, measure, 3000, args.repeats)
            c_only = max(t_dtai - calls * ovh, 1e-12)
            rows.append({
                "workload": name, "mode": mode, "measure": measure, "binary": binary,
                "dtaidistance_us": t_dtai * 1e6, "dtaidistance_overhead_us": calls * ovh * 1e6,
                "motionwarp_us": per * 1e6, "ratio": t_dtai / per, "ratio_c_only": c_only / per,
                "isa": r["isa"],
            })
    result = {
        "dtaidistance": dtaidistance.__version__, "frames": FRAMES, "curves": CURVES,
        "window": WINDOW, "radius": RADIUS, "band_cells": dtai_cells, "rows": rows,
    }
    if args.json:
        print(json.dumps(result))
        return
    print(f"dtaidistance {dtaidistance.__version__} (C, use_c=True) vs motionwarp, one core, "
          f"{FRAMES}x{FRAMES} frames, window={WINDOW} = radius {RADIUS} ({dtai_cells} cells per curve)")
    print(f"{'workload':34} {'ours':10} {'dtaidistance':>13} {'(call overhead)':>16} "
          f"{'ours µs':>9} {'ratio':>7} {'C-only ratio':>13}")
    for r in rows:
        print(f"{r['workload']:34} {r['measure']:10} {r['dtaidistance_us']:11.1f}µs "
              f"{r['dtaidistance_overhead_us']:14.1f}µs {r['motionwarp_us']:9.2f} "
              f"{r['ratio']:6.1f}x {r['ratio_c_only']:12.1f}x   [{r['isa']}]"
              + (f" {r['binary']}" if len(binaries) > 1 else ""))


if __name__ == "__main__":
    main()
