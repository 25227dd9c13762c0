#!/usr/bin/env python3
"""Replays a BVH file through the motionwarp C ABI with ctypes, one frame per mw_push, and
prints one event a line: "label start_frame end_frame score" (as examples/c/replay.c does).

    cargo build --release --workspace
    python3 examples/python/replay.py models/default.json take.bvh [target/release/libmotionwarp.so]

Only the standard library: ctypes loads libmotionwarp and mirrors include/motionwarp.h.
Every call's result is checked: a file of another skeleton (the model's channels missing), at
another frame rate than the model's, or malformed is a message on stderr and exit status 1.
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
    lib.mw_frame_time.argtypes = [rec]
    lib.mw_frame_time.restype = ctypes.c_double
    return lib


class BvhError(Exception):
    """A BVH file this example cannot read."""


def read_bvh(path):
    """("Joint.Channel" names in file order, seconds per frame, frames as lists of floats);
    BvhError when the file is malformed."""
    try:
        return parse_bvh(Path(path).read_text().split())
    except (IndexError, ValueError) as e:
        raise BvhError(f"malformed BVH ({e})") from None


def parse_bvh(tokens):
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
    if not names:
        raise BvhError("no CHANNELS in the hierarchy")
    frames = int(tokens[tokens.index("Frames:", i) + 1])
    time_at = tokens.index("Time:", i) + 1
    frame_time = float(tokens[time_at])
    if frames < 0 or not frame_time > 0:
        raise BvhError("bad MOTION header (Frames: N, then Frame Time: seconds)")
    start = time_at + 1
    w = len(names)
    if len(tokens) - start != frames * w:
        raise BvhError(
            f"{len(tokens) - start} values after the header, Frames: {frames} × {w} channels"
        )
    values = [float(v) for v in tokens[start:]]
    return names, frame_time, [values[f * w : (f + 1) * w] for f in range(frames)]


def main():
    if len(sys.argv) not in (3, 4):
        sys.exit(f"usage: {sys.argv[0]} MODEL.json TAKE.bvh [libmotionwarp.so]")
    lib_path = sys.argv[3] if len(sys.argv) == 4 else "target/release/libmotionwarp.so"
    try:
        lib = load(lib_path)
    except OSError as e:
        sys.exit(f"replay: cannot load the library: {e}")
    take = sys.argv[2]

    def fail(what):
        sys.exit(f"replay: {take}: {what}")

    r = lib.mw_open(sys.argv[1].encode())
    if not r:
        sys.exit(f"replay: {lib.mw_last_error().decode()}")
    try:
        names, frame_time, frames = read_bvh(take)
    except OSError as e:
        fail(e.strerror or e)
    except BvhError as e:
        fail(e)
    # The model's rate: this example does not resample (`motionwarp replay --fps` and
    # `serve` do), so a take at another rate would be read faster or slower.
    model_time = lib.mw_frame_time(r)
    if abs(frame_time - model_time) > 1e-3 * model_time:
        fail(
            f"{1 / frame_time:.3f} fps, the model {1 / model_time:.3f} fps: "
            "resample the take to the model's rate"
        )
    declared = (ctypes.c_char_p * len(names))(*[n.encode() for n in names])
    lacking = lib.mw_set_channels(r, declared, len(names))
    if lacking < 0:
        fail(lib.mw_last_error().decode())
    if lacking > 0:
        # Missing channels would read 0: a file of another skeleton gives no labels.
        have = set(names)
        model = [lib.mw_channel_name(r, i).decode() for i in range(lib.mw_channels(r))]
        missing = [m for m in model if m not in have]
        more = ", ..." if len(missing) > 5 else ""
        fail(
            f"lacks {lacking} of the model's {len(model)} channels: "
            f"{', '.join(missing[:5])}{more} (another skeleton?)"
        )

    event = Event()
    buf = (ctypes.c_float * len(names))()

    def show():
        print(f"{event.label.decode()} {event.start_frame} {event.end_frame} {event.score:.9g}")

    for index, values in enumerate(frames):
        buf[:] = values
        got = lib.mw_push(r, buf, len(names), index, ctypes.byref(event))
        if got < 0:
            fail(lib.mw_last_error().decode())
        if got == 1:
            show()
    while (got := lib.mw_flush(r, ctypes.byref(event))) == 1:
        show()
    if got < 0:
        fail(lib.mw_last_error().decode())
    lib.mw_close(r)


if __name__ == "__main__":
    main()
