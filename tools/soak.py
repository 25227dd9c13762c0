#!/usr/bin/env python3
"""Soak test of `motionwarp serve`: N performers x R Hz x T minutes over UDP on loopback.

Starts the daemon, sends every performer's skeleton and then its frames at R Hz (a synthetic
clip by default: each channel a slow sine with the performer's own phase, and a larger
"gesture" swing every few seconds; or a real BVH clip looped with --bvh), samples the
daemon's RSS and its counters line every --sample seconds, then stops it with SIGINT and
times the stop. Prints one JSON object (samples, final counters, stop time) and a Markdown
summary.

    python3 tools/soak.py --bin target/release/motionwarp --model models/default.json \
        --performers 50 --rate 120 --minutes 10

The sender is one Python thread pacing all performers on a fixed schedule; when it falls
behind it says so (`late_sends`). No dependency beyond the standard library.
"""
import argparse
import json
import math
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import threading
import time


def osc_string(s):
    b = s.encode() + b"\0"
    return b + b"\0" * (-len(b) % 4)


def osc_message(addr, args):
    tags = ","
    data = b""
    for a in args:
        if isinstance(a, str):
            tags += "s"
            data += osc_string(a)
        elif isinstance(a, int):
            tags += "i"
            data += struct.pack(">i", a)
        else:
            tags += "f"
            data += struct.pack(">f", a)
    return osc_string(addr) + osc_string(tags) + data


def frame_message(name, index, values):
    head = osc_string("/mocap/frame") + osc_string(",si" + "f" * len(values))
    return head + osc_string(name) + struct.pack(">i", index) + struct.pack(">%df" % len(values), *values)


def read_bvh(path):
    """Channel names (Joint.Channel) and frames of a BVH file (minimal reader)."""
    names, frames, joint, motion = [], [], None, False
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t:
                continue
            if motion:
                if t[0] in ("Frames:", "Frame"):
                    continue
                frames.append([float(x) for x in t])
            elif t[0] in ("ROOT", "JOINT"):
                joint = t[1]
            elif t[0] == "CHANNELS":
                names += ["%s.%s" % (joint, c) for c in t[2:]]
            elif t[0] == "MOTION":
                motion = True
    return names, frames


def rss_kib(pid, field="VmRSS"):
    """The process's resident set (KiB), or with field="VmHWM" its peak so far."""
    try:
        with open("/proc/%d/status" % pid) as f:
            for line in f:
                if line.startswith(field + ":"):
                    return int(line.split()[1])
    except OSError:
        return None


COUNTERS = re.compile(r"counters: (.*)")
ROUNDS = ("rounds", "round_p50_us", "round_p99_us")


def parse_counters(line):
    m = COUNTERS.search(line)
    if not m:
        return None
    # Counters after "dropped:" are drops by reason ("dropped_events" beside "events"),
    # but for the rounds' count and percentiles that close the line.
    kept, _, dropped = m.group(1).partition("dropped:")
    out = {}
    for k, v in re.findall(r"(\w+)=(\d+)", kept):
        out[k] = int(v)
    for k, v in re.findall(r"(\w+)=(\d+)", dropped):
        out[k if k in ROUNDS else "dropped_" + k] = int(v)
    return out


def stop_daemon(proc, log):
    """SIGINT, then the seconds until it exited (None: killed after 10 s) and the last
    counters line of its log."""
    t_sig = time.perf_counter()
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=10)
        stop_s = time.perf_counter() - t_sig
    except subprocess.TimeoutExpired:
        proc.kill()
        stop_s = None
    final = None
    with open(log) as f:
        for line in f:
            c = parse_counters(line)
            if c:
                final = c
    return stop_s, final


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--bin", default="target/release/motionwarp")
    ap.add_argument("--model", default="models/default.json")
    ap.add_argument("--performers", type=int, default=50)
    ap.add_argument("--rate", type=float, default=120.0, help="frames per second per performer")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--sample", type=float, default=10.0, help="seconds between samples")
    ap.add_argument("--port", type=int, default=9700)
    ap.add_argument("--bvh", help="loop this clip instead of synthetic frames")
    ap.add_argument("--workers", type=int)
    ap.add_argument("--extra", default="", help="more serve flags, space-separated")
    a = ap.parse_args()

    with open(a.model) as f:
        model_channels = json.load(f)["channels"]
    if a.bvh:
        channels, clip = read_bvh(a.bvh)
    else:
        channels, clip = model_channels, None

    events = tempfile.NamedTemporaryFile(prefix="soak-events-", suffix=".jsonl", delete=False)
    log = tempfile.NamedTemporaryFile(prefix="soak-log-", suffix=".txt", delete=False)
    cmd = [a.bin, "serve", "--model", a.model, "--listen", "127.0.0.1:%d" % a.port,
           "--events", events.name, "--stats-interval", str(a.sample),
           "--max-performers", str(max(64, a.performers))]
    if a.workers:
        cmd += ["--workers", str(a.workers)]
    cmd += a.extra.split()
    proc = subprocess.Popen(cmd, stderr=log, stdout=subprocess.DEVNULL)
    deadline = time.time() + 30
    while time.time() < deadline:
        with open(log.name) as f:
            if "ready" in f.read():
                break
        if proc.poll() is not None:
            sys.exit("serve exited: %s" % open(log.name).read())
        time.sleep(0.05)

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
    to = ("127.0.0.1", a.port)
    names = ["soak-%03d" % p for p in range(a.performers)]
    for n in names:
        sock.sendto(osc_message("/mocap/skeleton", [n] + channels), to)

    sent = [0]
    late = [0]
    stop = threading.Event()

    def values(p, i):
        if clip:
            return clip[(i + 37 * p) % len(clip)]
        t = i / a.rate
        phase = p * 0.61
        swing = 40.0 if (t + p * 0.37) % 4.0 < 1.0 else 4.0
        return [swing * math.sin(2 * math.pi * 0.5 * t + phase + 0.1 * c) for c in range(len(channels))]

    def sender():
        period = 1.0 / a.rate
        start = time.perf_counter()
        i = 0
        while not stop.is_set():
            for p, n in enumerate(names):
                sock.sendto(frame_message(n, i, values(p, i)), to)
                sent[0] += 1
            i += 1
            wait = start + i * period - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
            elif wait < -period:
                late[0] += 1

    th = threading.Thread(target=sender, daemon=True)
    t0 = time.time()
    th.start()
    samples = []
    end = t0 + a.minutes * 60
    while time.time() < end:
        time.sleep(min(a.sample, max(0.0, end - time.time())))
        counters = None
        with open(log.name) as f:
            for line in f:
                c = parse_counters(line)
                if c:
                    counters = c
        samples.append({"t_s": round(time.time() - t0, 1), "rss_kib": rss_kib(proc.pid),
                        "sent": sent[0], "late_sends": late[0], "counters": counters})
        s = samples[-1]
        print("t=%6.1fs rss=%s KiB sent=%d counters=%s" % (
            s["t_s"], s["rss_kib"], s["sent"],
            {k: (counters or {}).get(k) for k in ("frames", "taken", "events", "dropped_overload", "round_p99_us")}),
            file=sys.stderr, flush=True)
    stop.set()
    th.join()
    peak = rss_kib(proc.pid, "VmHWM")
    stop_s, final = stop_daemon(proc, log.name)
    with open(events.name) as f:
        n_events = sum(1 for _ in f)
    result = {"performers": a.performers, "rate_hz": a.rate, "minutes": a.minutes,
              "cmd": " ".join(cmd), "samples": samples, "final_counters": final,
              "events_written": n_events, "peak_rss_kib": peak, "stop_s": stop_s, "exit_code": proc.returncode,
              "sent": sent[0], "late_sends": late[0]}
    print(json.dumps(result))
    rss = [s["rss_kib"] for s in samples if s["rss_kib"]]
    if rss:
        print("\nRSS first/last/max sample: %.1f / %.1f / %.1f MiB; peak (VmHWM) %.1f MiB" % (
            rss[0] / 1024, rss[-1] / 1024, max(rss) / 1024, (peak or 0) / 1024), file=sys.stderr)
    print("stop after SIGINT: %s s; exit code %s; events written %d" % (
        None if stop_s is None else round(stop_s, 3), proc.returncode, n_events), file=sys.stderr)
    print("final counters: %s" % final, file=sys.stderr)
    os.unlink(events.name)
    os.unlink(log.name)


if __name__ == "__main__":
    main()
