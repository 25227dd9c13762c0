#!/usr/bin/env python3
"""Replays a BVH file through the motionwarp C ABI with ctypes, one frame per mw_push, and
prints one event a line: "label start_frame end_frame score" (as examples/c/replay.c does).

    cargo build --release --workspace
    python3 examples/python/replay.py models/default.json take.bvh [target/release/libmotionwarp.so]

Only the standard library: ctypes loads libmotionwarp and mirrors include/motionwarp.h.
"""

import ctypes
import sys
from pathlib import Path


class Event(ctypes.Structure):
    """mw_event."""

    _fields_ = [
        ("label", ctypes.c_char * 64),
        ("start_frame", ctypes.c_int64),
        ("end_frame", ctypes.c_int64),
        ("score", ctypes.c_float),
        ("emitted_frame", ctypes.c_int64),
    ]


def load(path):
    """The library with the signatures of include/motionwarp.h."""
    lib = ctypes.CDLL(str(path))
    rec = ctypes.c_void_p
    lib.mw_open.argtypes = [ctypes.c_char_p]
    lib.mw_open.restype = rec
    lib.mw_last_error.argtypes = []
    lib.mw_last_error.restype = ctypes.c_char_p
    lib.mw_channels.argtypes = [rec]
    lib.mw_channels.restype = ctypes.c_size_t
    lib.mw_channel_name.argtypes = [rec, ctypes.c_size_t]
    lib.mw_channel_name.restype = ctypes.c_char_p
    lib.mw_set_channels.argtypes = [rec, ctypes.POINTER(ctypes.c_char_p), ctypes.c_size_t]
    lib.mw_set_channels.restype = ctypes.c_int
    lib.mw_push.argtypes = [
        rec,
        ctypes.POINTER(ctypes.c_float),
        ctypes.c_size_t,
        ctypes.c_int64,
        ctypes.POINTER(Event),
    ]
    lib.mw_push.restype = ctypes.c_int
    lib.mw_flush.argtypes = [rec, ctypes.POINTER(Event)]
    lib.mw_flush.restype = ctypes.c_int
    lib.mw_close.argtypes = [rec]
    lib.mw_close.restype = None
    return lib


def read_bvh(path):
    """("Joint.Channel" names in file order, frames as lists of floats)."""
    tokens = Path(path).read_text().split()
    names, stack, pending, i = [], [], None, 0
    while tokens[i] != "MOTION":
        tok = tokens[i]
        if tok in ("ROOT", "JOINT"):
            i += 1
            pending = tokens[i]
        elif tok == "End":
            i += 1
            pending = "End Site"
        elif tok == "{":
            stack.append(pending)
        elif tok == "}":
            stack.pop()
        elif tok == "CHANNELS":
            k = int(tokens[i + 1])
            names += [f"{stack[-1]}.{c}" for c in tokens[i + 2 : i + 2 + k]]
            i += 1 + k
        i += 1
    frames = int(tokens[tokens.index("Frames:", i) + 1])
    start = tokens.index("Time:", i) + 2
    values = [float(v) for v in tokens[start : start + frames * len(names)]]
    w = len(names)
    return names, [values[f * w : (f + 1) * w] for f in range(frames)]


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(f"usage: {sys.argv[0]} MODEL.json TAKE.bvh [libmotionwarp.so]")
    lib_path = sys.argv[3] if len(sys.argv) == 4 else "target/release/libmotionwarp.so"
    lib = load(lib_path)
    r = lib.mw_open(sys.argv[1].encode())
    if not r:
        sys.exit(f"replay: {lib.mw_last_error().decode()}")
    names, frames = read_bvh(sys.argv[2])
    declared = (ctypes.c_char_p * len(names))(*[n.encode() for n in names])
    if lib.mw_set_channels(r, declared, len(names)) < 0:
        sys.exit(f"replay: {lib.mw_last_error().decode()}")

    event = Event()
    buf = (ctypes.c_float * len(names))()

    def show():
        print(f"{event.label.decode()} {event.start_frame} {event.end_frame} {event.score:.9g}")

    for index, values in enumerate(frames):
        buf[:] = values
        got = lib.mw_push(r, buf, len(names), index, ctypes.byref(event))
        if got < 0:
            sys.exit(f"replay: {lib.mw_last_error().decode()}")
        if got == 1:
            show()
    while lib.mw_flush(r, ctypes.byref(event)) == 1:
        show()
    lib.mw_close(r)


if __name__ == "__main__":
    main()
