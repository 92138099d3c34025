#!/usr/bin/env python3
"""Thread scaling of `raystream render` and `raystream trace`, 1 thread against N, as ratios within one run.

Rounds interleave the thread counts (1, N, then N, 1 in the next round, so slow drift falls on both alike), and
the figures are medians over the rounds. Every run records the load average before it, because on a shared
machine the wall-clock speed-up on N threads is bounded by the cores the other processes leave free: at a load
of L on C cores, N threads get about min(N, C * N / (L + N)) cores' worth.

Two figures per command:
- wall: median wall-clock time of the timed region (the render, or the fastest trace of --repeat) on 1 thread
  over that on N: the speed-up a user sees at that load;
- cpu: the worker threads' CPU time (`/proc/thread-self/schedstat`, printed by raystream as "(cpu ... s)") on N
  threads over that on 1: the work the parallel run adds (1.00 = none). It does not depend on the load much, and
  1 thread's CPU time over the N-thread run's wall time is the speed-up bounded by that work.

With --stages, every render command is also run counted (`--stats`), and a second table splits the worker
threads' time into the traverse stage, the shade stage (shading, light samples, spawning) and the rest (camera
rays, assembly, queues, film), each summed over the threads on N threads over 1: where the time a parallel render
adds goes. The stage clocks are read per batch (wall clock per thread), so on a loaded machine they include
preemption; take them on a quiet one. The trace rows are the reference: their CPU time hardly grows.

Usage (repository root, release build):
  python3 scripts/thread_scaling.py [--rounds 5] [--threads 2] [--stages] [--out docs/bench-threads/scaling.md]
"""

import json

import argparse
import os
import re
import statistics
import subprocess
import sys

BIN = "target/release/raystream"
SHARED = "../shared"
# The conference room's ray sets from ../shared/anchors/embree-rays (scripts/targets.py makes them under
# target/rays/ on first use); --rays overrides.
RAYS = "target/rays/conference"


def load():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def run(cmd, pattern):
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{out.stderr}")
    text = out.stdout + out.stderr
    m = re.search(pattern + r"\s+([0-9.]+) s\s+\(cpu ([0-9.]+) s\)", text)
    if not m:
        sys.exit(f"no timing in the output of {' '.join(cmd)}:\n{text}")
    return float(m.group(1)), float(m.group(2))


def commands(args):
    scene_conf = "scenes/conference.toml"
    cmds = []
    if os.path.exists(os.path.join(SHARED, "scenes/conference")):
        cmds.append((
            f"render conference {args.width}x{args.height} WRT, ray type 8x8, kernel auto (hybrid)",
            lambda t: [BIN, "render", scene_conf, "--width", str(args.width), "--height", str(args.height),
                       "--threads", str(t), "-o", "/tmp/scaling.png"],
            "render",
        ))
        cmds.append((
            f"render conference {args.width}x{args.height} WRT, ray type 8x8, kernel wide",
            lambda t: [BIN, "render", scene_conf, "--width", str(args.width), "--height", str(args.height),
                       "--threads", str(t), "--kernel", "wide", "-o", "/tmp/scaling.png"],
            "render",
        ))
        if not os.path.exists(os.path.join(args.rays, "primary.rays")):
            sys.exit(f"{args.rays}/primary.rays is absent: make the ray sets with scripts/targets.py (or "
                     "../shared/anchors/embree-rays), or pass --rays DIR")
        for kind in ["primary", "diffuse"]:
            cmds.append((
                f"trace conference {kind} rays (786,432), kernel auto, fastest of 3",
                lambda t, kind=kind: [BIN, "trace", os.path.join(SHARED, "scenes/conference/conference.obj"),
                                      "--rays", os.path.join(args.rays, f"{kind}.rays"), "--hits",
                                      "/tmp/scaling.hits", "--threads", str(t), "--repeat", "3"],
                "trace",
            ))
    cmds.append((
        f"render whitted {args.width}x{args.height} WRT, ray type 8x8, kernel auto (hybrid)",
        lambda t: [BIN, "render", "scenes/whitted.toml", "--width", str(args.width), "--height", str(args.height),
                   "--threads", str(t), "-o", "/tmp/scaling.png"],
        "render",
    ))
    return cmds


STATS = "/tmp/scaling-stats.json"


def stages(cmd):
    """Seconds in the traverse and shade stages, and the worker threads' CPU time, of one counted render."""
    _, cpu = run(cmd + ["--stats", STATS], "render")
    with open(STATS) as f:
        records = json.load(f)["stats"]["records"]
    traverse = sum(r["traverse_ns"] for r in records) / 1e9
    shade = sum(r["shade_ns"] for r in records) / 1e9
    return traverse, shade, cpu - traverse - shade


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--stages", action="store_true", help="also split the renders' time by stage (see above)")
    ap.add_argument("--out", default=None, help="also write the Markdown table here")
    ap.add_argument("--rays", default=RAYS, help="the conference room's ray sets (primary.rays, diffuse.rays)")
    args = ap.parse_args()
    n = args.threads
    rows = []
    for name, cmd, pattern in commands(args):
        wall = {1: [], n: []}
        cpu = {1: [], n: []}
        loads = []
        for r in range(args.rounds):
            for t in ([1, n] if r % 2 == 0 else [n, 1]):
                loads.append(load())
                w, c = run(cmd(t), pattern)
                wall[t].append(w)
                cpu[t].append(c)
            print(f"{name}: round {r + 1}: 1 thread {wall[1][-1]:.3} s (cpu {cpu[1][-1]:.3}), "
                  f"{n} threads {wall[n][-1]:.3} s (cpu {cpu[n][-1]:.3}), load {loads[-1]:.2}", file=sys.stderr)
        med = {t: statistics.median(wall[t]) for t in wall}
        cmed = {t: statistics.median(cpu[t]) for t in cpu}
        pair_ratios = [a / b for a, b in zip(wall[1], wall[n])]
        rows.append((name, med[1], med[n], med[1] / med[n], statistics.median(pair_ratios), min(pair_ratios),
                     max(pair_ratios), cmed[1], cmed[n], cmed[n] / cmed[1], cmed[1] / med[n], min(loads),
                     max(loads)))
    lines = [
        f"| command | wall 1 thread (s) | wall {n} threads (s) | wall speed-up (medians) | median of round "
        f"ratios (range) | cpu 1 thread (s) | cpu {n} threads (s) | cpu {n} / cpu 1 | cpu 1 / wall {n} | "
        "load (1 min) |",
        "|---|---:|---:|---:|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]:.3f} | {r[2]:.3f} | **{r[3]:.2f}x** | {r[4]:.2f}x ({r[5]:.2f}-{r[6]:.2f}) | "
                     f"{r[7]:.3f} | {r[8]:.3f} | {r[9]:.3f} | {r[10]:.2f}x | {r[11]:.1f}-{r[12]:.1f} |")
    if args.stages:
        lines += ["", f"| render (counted) | stage | 1 thread (s) | {n} threads (s) | {n} / 1 |", "|---|---|---:|---:|---:|"]
        for name, cmd, pattern in commands(args):
            if pattern != "render":
                continue
            split = {1: [], n: []}
            for r in range(args.rounds):
                for t in ([1, n] if r % 2 == 0 else [n, 1]):
                    split[t].append(stages(cmd(t)))
            for k, stage in enumerate(["traverse", "shade", "rest (cpu - both)"]):
                a = statistics.median(x[k] for x in split[1])
                b = statistics.median(x[k] for x in split[n])
                lines.append(f"| {name} | {stage} | {a:.3f} | {b:.3f} | {b / a:.3f} |")
    table = "\n".join(lines)
    print(table)
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        with open(args.out, "w") as f:
            f.write(f"<!-- python3 scripts/thread_scaling.py --rounds {args.rounds} --threads {n} "
                    f"--width {args.width} --height {args.height}{' --stages' if args.stages else ''} -->\n\n{table}\n")


if __name__ == "__main__":
    main()
