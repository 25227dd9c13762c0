#!/usr/bin/env python3
"""Peer baselines on exactly the folds of `motionwarp eval --hold-out-column`.

Runs public time-series classifiers on the clips that `motionwarp eval` reads, held out
the way `motionwarp eval --hold-out-column COLUMN` holds them out (each value of COLUMN
is the test set once, every other clip of the labels CSV trains), and prints the
accuracy of every fold and pooled, so the README can compare with peers on identical
splits:

  rocket      aeon's RocketClassifier (10,000 kernels, ridge), clips resampled to 64
              frames and z-normalised per curve; one row per seed (default 0, 1, 2).
  ddtw        aeon's 1-NN with derivative DTW (window 10 % of the length), the same
              resampled, z-normalised clips.
  dtai-dtw    dtaidistance's dependent (multivariate) DTW, 1-NN, on the clips at their
              own length and scale (no resampling, no z-normalisation), window 10 % of
              the longer clip, widened to the length difference so every pair has a path.

Features are read from the BVH files the way motionwarp's default feature map does
(`--rotation quaternion --heading absolute --root-position auto`): every joint's Euler
channels composed in the order they appear (intrinsic, `R = R_first · R_second ·
R_third`), the unit quaternion with `w ≥ 0` (first non-zero component positive on
`w = 0`), scaled by 360/π; then the root's travel: the X/Y/Z positions of the joint
`--root-position auto` picks (in each clip the first joint, in file order, whose
positions move by more than 1e-4; for the data set the one most clips pick: `Hips` in
Bandai), relative to the clip's first frame, in file units. `--features euler` uses the
raw rotation channels in degrees instead; `--root-position none` drops the positions.

Usage:
  python3 tools/baselines.py [--data DIR] [--labels CSV] [--label-column content]
      [--hold-out-column style] [--methods rocket,ddtw,dtai-dtw] [--seeds 0,1,2]
      [--features quaternion|euler] [--root-position auto|none] [--no-znorm] [--json]

Install the pinned libraries first (a venv anywhere outside the repository):
  python3 -m venv VENV && VENV/bin/pip install -r tools/requirements-baselines.txt
  OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 taskset -c 0 nice -n 10 VENV/bin/python tools/baselines.py
"""

import argparse
import csv
import json
import math
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_DATA = os.path.join(ROOT, "..", "shared", "data", "bandai-2")
RESAMPLED = 64
WINDOW = 0.10


class BvhError(Exception):
    """A BVH file that cannot be read, with the file and line."""


def read_bvh(path):
    """Channel names (`Joint.Channel`) and frames × channels values of one BVH file."""
    names, joint_stack, last = [], [], None
    with open(path, encoding="utf-8", errors="replace") as f:
        lines = f.read().splitlines()
    i = 0
    while i < len(lines):
        tok = lines[i].split()
        i += 1
        if not tok:
            continue
        if tok[0] in ("ROOT", "JOINT"):
            last = tok[1] if len(tok) > 1 else f"joint{len(names)}"
        elif tok[0] == "End":
            last = None
        elif tok[0] == "{":
            joint_stack.append(last)
        elif tok[0] == "}":
            joint_stack.pop()
        elif tok[0] == "CHANNELS":
            joint = joint_stack[-1]
            try:
                n = int(tok[1])
            except (IndexError, ValueError):
                raise BvhError(f"{path}:{i}: bad CHANNELS line")
            names += [f"{joint}.{c}" for c in tok[2 : 2 + n]]
        elif tok[0] == "MOTION":
            break
    frames = None
    rows = []
    for j in range(i, len(lines)):
        s = lines[j].strip()
        if not s:
            continue
        if s.startswith("Frames:"):
            frames = int(s.split()[1])
        elif s.startswith("Frame Time:"):
            continue
        else:
            try:
                row = [float(v) for v in s.split()]
            except ValueError:
                raise BvhError(f"{path}:{j + 1}: a frame line that is not numbers")
            if len(row) != len(names):
                raise BvhError(
                    f"{path}:{j + 1}: {len(row)} values, the hierarchy has {len(names)} channels"
                )
            rows.append(row)
    if frames is not None and frames != len(rows):
        raise BvhError(f"{path}: header says {frames} frames, {len(rows)} frame lines")
    if not rows:
        raise BvhError(f"{path}: no frames")
    return names, np.asarray(rows, dtype=np.float64)


def _axis_quat(axis, rad):
    """Quaternions (…, 4) of rotations by `rad` (…) about axis 0/1/2 = X/Y/Z."""
    q = np.zeros(rad.shape + (4,))
    q[..., 0] = np.cos(rad / 2)
    q[..., 1 + axis] = np.sin(rad / 2)
    return q


def _qmul(a, b):
    """Hamilton product of quaternion arrays (…, 4)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def moving_root(names, values):
    """The joint `--root-position auto` picks in one clip: the first (file order) whose
    position channels move by more than 1e-4, else the first with any; None without."""
    first = None
    for k, n in enumerate(names):
        joint, chan = n.rsplit(".", 1)
        if not chan.lower().endswith("position"):
            continue
        first = first or joint
        if np.ptp(values[:, k]) > 1e-4:
            return joint
    return first


def travel(names, values, root):
    """Frames × 3 (or fewer) positions of `root` relative to the first frame."""
    cols = []
    for k, n in enumerate(names):
        joint, chan = n.rsplit(".", 1)
        if joint == root and chan.lower().endswith("position"):
            cols.append(k)
    if not cols:
        sys.exit(f"--root-position {root}: no such joint with position channels")
    pos = values[:, cols]
    return pos - pos[:1]


def features(names, values, kind, root=None):
    """Frames × curves features, as motionwarp's default map computes them: rotations,
    then the travel of `root` (None: no positions)."""
    rot = rotation_features(names, values, kind)
    if root is None:
        return rot
    return np.concatenate([rot, travel(names, values, root)], axis=1)


def rotation_features(names, values, kind):
    """Frames × curves rotation features."""
    joints = {}
    order = []
    for k, n in enumerate(names):
        joint, chan = n.rsplit(".", 1)
        if chan.lower().endswith("rotation"):
            if joint not in joints:
                joints[joint] = []
                order.append(joint)
            joints[joint].append((k, "xyz".index(chan[0].lower())))
    if kind == "euler":
        cols = [k for j in order for k, _ in joints[j]]
        return values[:, cols]
    out = []
    for j in order:
        q = np.zeros((values.shape[0], 4))
        q[:, 0] = 1.0
        for k, axis in joints[j]:
            q = _qmul(q, _axis_quat(axis, np.radians(values[:, k])))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        # The canonical sign: w >= 0, or the first non-zero component positive.
        key = np.where(np.abs(q) > 1e-12, q, 0.0)
        first = np.argmax(np.abs(key) > 0, axis=1)
        sign = np.sign(key[np.arange(len(q)), first])
        sign[sign == 0] = 1.0
        out.append(q * sign[:, None] * (360.0 / math.pi))
    return np.concatenate(out, axis=1)


def load_clips(data, labels, label_column, hold_column, kind, root_position="auto"):
    """(files, labels, groups, clips, root) in the labels CSV's order; clips are frames ×
    curves; root is the joint whose travel they carry (None: none)."""
    files, y, g, raw = [], [], [], []
    with open(labels, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        for col in ("file", label_column, hold_column):
            if col not in (reader.fieldnames or []):
                sys.exit(f"{labels}: no column `{col}` (columns: {reader.fieldnames})")
        for line, row in enumerate(reader, start=2):
            path = row["file"]
            if not os.path.isabs(path):
                path = os.path.join(os.path.dirname(labels), path)
            if not os.path.exists(path):
                path = os.path.join(data, os.path.basename(row["file"]))
            if not os.path.exists(path):
                sys.exit(f"{labels}:{line}: {row['file']} not found")
            names, values = read_bvh(path)
            files.append(os.path.basename(path))
            y.append(row[label_column])
            g.append(row[hold_column])
            raw.append((names, values))
    root = None
    if root_position == "auto":
        # One joint for the whole data set, the one most clips pick (`bvh::load_all`).
        picks = [moving_root(n, v) for n, v in raw]
        picks = [p for p in picks if p is not None]
        root = max(sorted(set(picks)), key=picks.count) if picks else None
    elif root_position != "none":
        root = root_position
    clips = [features(n, v, kind, root) for n, v in raw]
    return files, np.asarray(y), np.asarray(g), clips, root


def resample(clip, frames=RESAMPLED):
    """Linear resampling of every curve to `frames` frames, as curves × frames."""
    n = clip.shape[0]
    src = np.linspace(0.0, n - 1.0, frames)
    return np.stack([np.interp(src, np.arange(n), clip[:, c]) for c in range(clip.shape[1])])


def znorm(x):
    """Per clip and curve z-normalisation; a constant curve becomes zeros."""
    mu = x.mean(axis=-1, keepdims=True)
    sd = x.std(axis=-1, keepdims=True)
    return np.where(sd > 1e-8, (x - mu) / np.where(sd > 1e-8, sd, 1.0), 0.0)


def folds(groups):
    """Every held-out value, in sorted order (how `motionwarp eval` orders its folds)."""
    return sorted(set(groups.tolist()))


def run_rocket(X, y, groups, seed):
    from aeon.classification.convolution_based import RocketClassifier

    pred = np.empty_like(y)
    for held in folds(groups):
        test = groups == held
        clf = RocketClassifier(n_kernels=10000, random_state=seed, n_jobs=1)
        clf.fit(X[~test], y[~test])
        pred[test] = clf.predict(X[test])
    return pred


def run_ddtw(X, y, groups):
    from aeon.classification.distance_based import KNeighborsTimeSeriesClassifier

    pred = np.empty_like(y)
    for held in folds(groups):
        test = groups == held
        clf = KNeighborsTimeSeriesClassifier(
            distance="ddtw", distance_params={"window": WINDOW}, n_neighbors=1, n_jobs=1
        )
        clf.fit(X[~test], y[~test])
        pred[test] = clf.predict(X[test])
    return pred


def run_dtai(clips, y, groups):
    from dtaidistance import dtw_ndim

    n = len(clips)
    series = [np.ascontiguousarray(c, dtype=np.double) for c in clips]
    d = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(i + 1, n):
            if groups[i] == groups[j]:
                continue  # never compared: one of them is always held out with the other
            a, b = series[i], series[j]
            w = max(math.ceil(WINDOW * max(len(a), len(b))), abs(len(a) - len(b)) + 1)
            d[i, j] = d[j, i] = dtw_ndim.distance(a, b, window=w, use_c=True)
    pred = np.empty_like(y)
    for held in folds(groups):
        test = np.flatnonzero(groups == held)
        train = np.flatnonzero(groups != held)
        for i in test:
            pred[i] = y[train[np.argmin(d[i, train])]]
    return pred


def score(name, pred, y, groups, seconds):
    per = {}
    for held in folds(groups):
        m = groups == held
        per[held] = {"right": int((pred[m] == y[m]).sum()), "clips": int(m.sum())}
    right = int((pred == y).sum())
    return {
        "method": name,
        "folds": per,
        "right": right,
        "clips": len(y),
        "accuracy": right / len(y),
        "seconds": round(seconds, 1),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=DEFAULT_DATA)
    ap.add_argument("--labels", default=None, help="default: DATA/labels.csv")
    ap.add_argument("--label-column", default="content")
    ap.add_argument("--hold-out-column", default="style")
    ap.add_argument("--methods", default="rocket,ddtw,dtai-dtw")
    ap.add_argument("--seeds", default="0,1,2", help="ROCKET seeds")
    ap.add_argument("--features", choices=["quaternion", "euler"], default="quaternion")
    ap.add_argument(
        "--root-position",
        default="auto",
        help="auto (motionwarp's default), none, or a joint name: whose travel to add",
    )
    ap.add_argument(
        "--no-znorm",
        action="store_true",
        help="resample only (ROCKET, DDTW): z-normalising near-constant curves amplifies their noise",
    )
    ap.add_argument("--json", action="store_true", help="one JSON object per method")
    a = ap.parse_args()
    if not os.path.isdir(a.data):
        sys.exit(f"{a.data}: no such folder (the Bandai clips live in ../shared/data/bandai-2)")
    labels = a.labels or os.path.join(a.data, "labels.csv")
    try:
        files, y, groups, clips, root = load_clips(
            a.data, labels, a.label_column, a.hold_out_column, a.features, a.root_position
        )
    except BvhError as e:
        sys.exit(str(e))
    print(
        f"{len(clips)} clips, {clips[0].shape[1]} curves, root travel: {root or 'none'}",
        file=sys.stderr,
    )
    scale = (lambda x: x) if a.no_znorm else znorm
    X = np.stack([scale(resample(c)) for c in clips])
    results = []
    for method in a.methods.split(","):
        t = time.process_time()
        if method == "rocket":
            for seed in [int(s) for s in a.seeds.split(",")]:
                t = time.process_time()
                pred = run_rocket(X, y, groups, seed)
                results.append(score(f"rocket seed {seed}", pred, y, groups, time.process_time() - t))
                report(results[-1], a.json)
            continue
        if method == "ddtw":
            pred = run_ddtw(X, y, groups)
        elif method == "dtai-dtw":
            pred = run_dtai(clips, y, groups)
        else:
            sys.exit(f"unknown method `{method}` (rocket, ddtw, dtai-dtw)")
        results.append(score(method, pred, y, groups, time.process_time() - t))
        report(results[-1], a.json)


def report(r, as_json):
    if as_json:
        print(json.dumps(r), flush=True)
        return
    folds_txt = "  ".join(f"{k} {v['right']}/{v['clips']}" for k, v in r["folds"].items())
    print(
        f"{r['method']:<14} {r['right']}/{r['clips']} = {r['accuracy']:.3f}   {folds_txt}"
        f"   ({r['seconds']} s CPU)",
        flush=True,
    )


if __name__ == "__main__":
    main()
