#!/usr/bin/env python3
"""What joining costs `motionwarp serve`, and whether a flood of names hurts a real performer.

Two measurements over UDP on loopback (no dependency beyond the standard library; the
helpers are tools/soak.py's):

  joins  N new names, each sending its skeleton and one frame, to a daemon with one worker:
         the worker thread's CPU time per join (from /proc/PID/task/TID/schedstat, ns) and
         the daemon's RSS growth per performer.

         python3 tools/soak_join.py joins --model M.json --names 1000

  burst  A performer streams a take (BVH, e.g. `motionwarp synth --stream`) at its frame
         rate, alone; then again right after BURST one-frame names were sent as fast as
         possible. Prints both runs' events (label, frames) and each event's latency (from
         sending the frame it was emitted at to its line in --events), and whether the
         events are the same, and the daemon's RSS after and at its peak (VmHWM). Sent as
         fast as Python can, most of the names are lost in the kernel's socket buffer before
         the daemon sees them; --pace N pauses 1 ms after every N names so that all of them
         arrive (the counters' `packets` says how many did).

         python3 tools/soak_join.py burst --model models/default.json --bvh take.bvh \\
             --burst 20000 [--pace 100]

Each run starts its own daemon and stops it with SIGINT (the stop time is printed).
"""
import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from soak import frame_message, osc_message, read_bvh, rss_kib, stop_daemon  # noqa: E402


def start(a, extra):
    events = tempfile.NamedTemporaryFile(prefix="join-events-", suffix=".jsonl", delete=False)
    log = tempfile.NamedTemporaryFile(prefix="join-log-", suffix=".txt", delete=False)
    cmd = [a.bin, "serve", "--model", a.model, "--listen", "127.0.0.1:%d" % a.port,
           "--events", events.name] + extra + a.extra.split()
    proc = subprocess.Popen(cmd, stderr=log, stdout=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        with open(log.name) as f:
            if "ready" in f.read():
                return proc, events.name, log.name, cmd
        if proc.poll() is not None:
            sys.exit("serve exited: %s" % open(log.name).read())
        time.sleep(0.05)
    sys.exit("serve did not get ready in 60 s")


def worker_ns(pid):
    """CPU time of the worker threads (ns), summed."""
    total = 0
    for tid in os.listdir("/proc/%d/task" % pid):
        try:
            with open("/proc/%d/task/%s/comm" % (pid, tid)) as f:
                if not f.read().startswith("mw-worker"):
                    continue
            with open("/proc/%d/task/%s/schedstat" % (pid, tid)) as f:
                total += int(f.read().split()[0])
        except OSError:
            pass
    return total


def settle(pid, quiet=1.0, limit=120):
    """Waits until the workers have used under 1 % of a core for `quiet` seconds (an idle
    worker still wakes every 50 ms to look for silent performers)."""
    t0 = time.time()
    last, since = worker_ns(pid), time.time()
    while time.time() - t0 < limit:
        time.sleep(quiet)
        now = worker_ns(pid)
        if now - last < 0.01 * (time.time() - since) * 1e9:
            return now
        last, since = now, time.time()
    return last


def joins(a):
    with open(a.model) as f:
        channels = json.load(f)["channels"]
    proc, events, log, cmd = start(a, ["--workers", "1", "--max-performers", str(a.names)])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to = ("127.0.0.1", a.port)
    frame = [0.0] * len(channels)
    time.sleep(0.5)
    cpu0, rss0 = settle(proc.pid), rss_kib(proc.pid)
    t0 = time.time()
    for i in range(a.names):
        name = "join-%05d" % i
        sock.sendto(osc_message("/mocap/skeleton", [name] + channels), to)
        sock.sendto(frame_message(name, 0, frame), to)
        if i % 50 == 49:
            time.sleep(0.02)  # the socket buffer holds a few hundred datagrams
    cpu1, rss1 = settle(proc.pid), rss_kib(proc.pid)
    span = time.time() - t0
    # What the idle workers use now (sweeps for silent performers), over as long again,
    # is not the joins' work.
    idle0 = worker_ns(proc.pid)
    time.sleep(span)
    idle = (worker_ns(proc.pid) - idle0)
    took, final = stop_daemon(proc, log)
    n = (final or {}).get("performers_created") or a.names
    out = {"mode": "joins", "cmd": " ".join(cmd), "names_sent": a.names,
           "worker_ms_per_join": (cpu1 - cpu0 - idle) / 1e6 / n,
           "worker_ms_total": (cpu1 - cpu0) / 1e6, "idle_ms_as_long": idle / 1e6,
           "span_s": span,
           "rss_kib_before": rss0, "rss_kib_after": rss1,
           "rss_mib_per_performer": (rss1 - rss0) / 1024 / n,
           "stop_s": took, "final_counters": final}
    print(json.dumps(out))
    print("%d joins in %.1f s: %.1f ms of worker CPU (%.1f ms idle as long): %.3f ms each, RSS %.1f -> %.1f MiB (%.3f MiB each); stop %s s"
          % (n, span, out["worker_ms_total"], out["idle_ms_as_long"], out["worker_ms_per_join"], rss0 / 1024, rss1 / 1024,
             out["rss_mib_per_performer"], None if took is None else round(took, 3)),
          file=sys.stderr)
    os.unlink(events)
    os.unlink(log)


def stream(a, burst):
    channels, clip = read_bvh(a.bvh)
    proc, events, log, cmd = start(a, ["--max-performers", "64"])
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 22)
    to = ("127.0.0.1", a.port)
    t_burst = None
    if burst:
        # Frames of the model's width: each name becomes a performer (until the table is
        # full), as a misconfigured bridge's would.
        with open(a.model) as f:
            one = [0.0] * len(json.load(f)["channels"])
        t = time.perf_counter()
        for i in range(burst):
            sock.sendto(frame_message("burst-%05d" % i, 0, one), to)
            if a.pace and i % a.pace == a.pace - 1:
                time.sleep(0.001)
        t_burst = time.perf_counter() - t
    seen = {}  # line number -> arrival time
    done = threading.Event()

    def tail():
        with open(events) as f:
            n = 0
            while not done.is_set():
                line = f.readline()
                if line:
                    seen[n] = (time.perf_counter(), json.loads(line))
                    n += 1
                else:
                    time.sleep(0.002)

    th = threading.Thread(target=tail, daemon=True)
    th.start()
    sock.sendto(osc_message("/mocap/skeleton", [a.performer] + channels), to)
    period = 1.0 / a.fps
    sent_at = []
    t0 = time.perf_counter()
    for i, f in enumerate(clip):
        wait = t0 + i * period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        sent_at.append(time.perf_counter())
        sock.sendto(frame_message(a.performer, i, f), to)
    time.sleep(2.0)  # the last gesture is decided after a short silence
    done.set()
    th.join()
    rss, peak = rss_kib(proc.pid), rss_kib(proc.pid, "VmHWM")
    took, final = stop_daemon(proc, log)
    evs = []
    for n in sorted(seen):
        at, e = seen[n]
        if e["performer"] != a.performer:
            continue
        k = e["emitted_frame"]
        lat = at - sent_at[k] if 0 <= k < len(sent_at) else None
        evs.append({"label": e["label"], "start": e["start_frame"], "end": e["end_frame"],
                    "emitted": k, "latency_ms": None if lat is None else round(lat * 1e3, 1)})
    os.unlink(events)
    os.unlink(log)
    return {"burst": burst, "burst_send_s": t_burst, "cmd": " ".join(cmd), "events": evs,
            "rss_kib": rss, "peak_rss_kib": peak, "stop_s": took, "final_counters": final}


def burst(a):
    if a.fps is None:
        with open(a.model) as f:
            a.fps = 1.0 / json.load(f)["frame_time"]
    alone = stream(a, 0)
    after = stream(a, a.burst)
    key = lambda r: [(e["label"], e["start"], e["end"], e["emitted"]) for e in r["events"]]
    same = key(alone) == key(after)
    print(json.dumps({"mode": "burst", "alone": alone, "after_burst": after, "same_events": same}))
    for name, r in (("alone", alone), ("after %d names" % a.burst, after)):
        lat = sorted(e["latency_ms"] for e in r["events"] if e["latency_ms"] is not None)
        print("%s: %d events, latency ms min/median/max %s, RSS %.1f MiB (peak %.1f), stop %s s, counters %s"
              % (name, len(r["events"]),
                 "/".join("%.1f" % x for x in (lat[0], lat[len(lat) // 2], lat[-1])) if lat else "-",
                 (r["rss_kib"] or 0) / 1024, (r["peak_rss_kib"] or 0) / 1024, None if r["stop_s"] is None else round(r["stop_s"], 3),
                 {k: (r["final_counters"] or {}).get(k) for k in
                  ("packets", "performers", "dropped_performers_refused", "evicted", "dropped_overload")}),
              file=sys.stderr)
    print("same events (label, start, end, emitted frame): %s" % same, file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=["joins", "burst"])
    ap.add_argument("--bin", default="target/release/motionwarp")
    ap.add_argument("--model", default="models/default.json")
    ap.add_argument("--port", type=int, default=9710)
    ap.add_argument("--extra", default="", help="more serve flags, space-separated")
    ap.add_argument("--names", type=int, default=1000, help="joins: new names")
    ap.add_argument("--burst", type=int, default=20000, help="burst: one-frame names first")
    ap.add_argument("--pace", type=int, default=0,
                    help="burst: pause 1 ms after every PACE names (0: never)")
    ap.add_argument("--bvh", help="burst: the real performer's take")
    ap.add_argument("--performer", default="dancer")
    ap.add_argument("--fps", type=float, help="burst: send rate (default: the model's)")
    a = ap.parse_args()
    if a.mode == "joins":
        joins(a)
    else:
        if not a.bvh:
            sys.exit("burst needs --bvh")
        burst(a)


if __name__ == "__main__":
    main()
