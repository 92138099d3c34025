#!/usr/bin/env python3
"""Issue 8's performance targets, measured in one run, written to docs/targets.md (and targets.json).

What it runs, one thread unless said otherwise, default release build (no RUSTFLAGS: the product a user gets):
1. the ray sets of `../shared/anchors/embree-rays` for the conference room and the bunny view (made under
   target/rays/ on first use; 786,432 rays per set: primary, reflection, diffuse, shadow);
2. `examples/wide_packets` with `--features embree,obvhs` on each scene: the single-ray BVH8 kernel (`wide`), the
   hybrid at 4x4 and 8x8, Embree 3's single-ray and stream modes and obvhs's CWBVH on the same rays in the same
   order, rounds interleaved chunk by chunk, medians of thread CPU time;
3. `raystream bench --render-vs-trace scenes/conference.toml`: a full render against a trace-only replay of its
   own batches (RCS and WRT, 1024x768, ray type 8x8);
4. with --scaling, `scripts/thread_scaling.py` (1 thread against 2, interleaved).

Each target gets its measured figure and "met" or "missed by N%". Nothing is skipped quietly: without
../shared, Embree (libembree-dev) or the harness, the script stops and says what is missing.

Usage (repository root):
  python3 scripts/targets.py [--rounds 7] [--scaling] [--out docs/targets.md]
"""

import argparse
import datetime
import json
import os
import re
import subprocess
import sys

SHARED = "../shared"
HARNESS = os.path.join(SHARED, "anchors/embree-rays")
SETS = ["primary", "reflection", "diffuse", "shadow"]
# The views of docs/kernels.md and docs/bvh.md: width, height, eye, look-at, field of view, point light.
VIEWS = {
    "conference": ("scenes/conference/conference.obj",
                   "1024 768 1500 450 500 0 100 -400 60 300 600 -200"),
    "bunny": ("scenes/bunny/bunny.obj", "1024 768 0.07 0.14 0.2 -0.017 0.11 0.0 40 0.3 0.6 0.4"),
}
SIZES = "16,64"
WIDTH = "8"
SINGLE_AT = "2"


def die(msg):
    sys.exit(f"targets.py: {msg}")


def sh(cmd, **kw):
    print("+ " + " ".join(cmd), file=sys.stderr)
    out = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if out.returncode != 0:
        die(f"failed ({out.returncode}): {' '.join(cmd)}\n{out.stdout[-2000:]}{out.stderr[-4000:]}")
    return out.stdout


def load():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def check_inputs(args):
    """Every input before any work, so that a missing file costs a second, not a build."""
    if not os.path.isdir(SHARED):
        die(f"{SHARED} is absent: the conference room, the bunny and the Embree harness live there")
    for scene, (obj, _) in VIEWS.items():
        if not os.path.isfile(os.path.join(SHARED, obj)):
            die(f"{os.path.join(SHARED, obj)} is absent (the {scene} scene)")
    if not os.access(HARNESS, os.X_OK):
        die(f"{HARNESS} is absent or not executable (the Embree ray harness)")
    if not os.path.exists("/usr/include/embree3/rtcore.h"):
        die("Embree 3 is not installed (apt-get install libembree-dev): the peers run in-process")
    if not os.path.isfile("scenes/conference.toml"):
        die("run from the repository root (scenes/conference.toml not found)")
    if os.environ.get("RUSTFLAGS"):
        die(f"RUSTFLAGS is set ({os.environ['RUSTFLAGS']!r}): the targets are for the default build")
    out_dir = os.path.dirname(args.out) or "."
    if not os.path.isdir(out_dir):
        die(f"{out_dir} does not exist (the directory of --out)")


def ensure_rays(root):
    dirs = {}
    for scene, (obj, view) in VIEWS.items():
        d = os.path.join(root, scene)
        files = [f"{s}.rays" for s in SETS] + [f"{s}.embree.hits" for s in SETS[:3]] + ["shadow.embree.occluded"]
        if not all(os.path.isfile(os.path.join(d, f)) for f in files):
            os.makedirs(d, exist_ok=True)
            # One timing repetition: only the rays and the answers are used.
            sh([HARNESS, os.path.join(SHARED, obj)] + view.split() + [d, "1"])
        dirs[scene] = d
    return dirs


def wide_packets(scene, rays, rounds):
    obj = os.path.join(SHARED, VIEWS[scene][0])
    out = sh(["target/release/examples/wide_packets", obj, rays, "--rounds", str(rounds), "--clock", "cpu",
              "--sizes", SIZES, "--widths", WIDTH, "--single-at", SINGLE_AT])
    res, isa = {}, None
    for line in out.splitlines():
        m = re.search(r"ISA (\S+)", line)
        if m and isa is None:
            isa = m.group(1)
        if line[:11].strip() in SETS and len(line) > 38:
            cols = line[38:].split()
            res[(line[:11].strip(), line[12:38].strip())] = float(cols[0])
    if not res:
        die(f"no timings in wide_packets' output:\n{out}")
    return res, isa, out


def verdict(value, target):
    if value >= target:
        return "met"
    return f"missed by {100 * (1 - value / target):.0f}%"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds per kernel (medians)")
    ap.add_argument("--rays", default="target/rays", help="where the harness's ray sets are kept")
    ap.add_argument("--scaling", action="store_true", help="also run scripts/thread_scaling.py (2 threads)")
    ap.add_argument("--out", default="docs/targets.md")
    args = ap.parse_args()
    check_inputs(args)
    dirs = ensure_rays(args.rays)
    sh(["cargo", "build", "--release", "--features", "embree,obvhs", "--example", "wide_packets"])
    sh(["cargo", "build", "--release"])
    commit = sh(["git", "rev-parse", "--short=12", "HEAD"]).strip()
    dirty = sh(["git", "status", "--porcelain", "--untracked-files=no"]).strip() != ""
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    started, load0 = datetime.datetime.now(datetime.timezone.utc), load()

    rows, raw = [], {}
    isa = None
    for scene, d in dirs.items():
        res, isa, out = wide_packets(scene, d, args.rounds)
        raw[scene] = {f"{s} / {k}": v for (s, k), v in res.items()}
        for s in SETS:
            ours = {k: v for (ss, k), v in res.items() if ss == s and (k.startswith("wide") or k.startswith("hybrid"))}
            wide = res[(s, "wide (single ray)")]
            hybrids = {k: v for k, v in ours.items() if k.startswith("hybrid")}
            best_k = max(ours, key=ours.get)
            emb = {k: v for (ss, k), v in res.items() if ss == s and k.startswith("embree")}
            emb_k = max(emb, key=emb.get)
            obv = res[(s, "obvhs cwbvh")]
            r = ours[best_k] / emb[emb_k]
            rows.append((f"{scene} {s}: raystream best over Embree best", f"{r:.2f}x ({best_k} {ours[best_k]:.2f}"
                         f" / {emb_k} {emb[emb_k]:.2f} Mrays/s)", ">= 1.0x", verdict(r, 1.0)))
            r = ours[best_k] / obv
            rows.append((f"{scene} {s}: raystream best over obvhs", f"{r:.2f}x (obvhs {obv:.2f} Mrays/s)",
                         ">= 2.0x", verdict(r, 2.0)))
            worst_k = min(hybrids, key=hybrids.get)
            r = hybrids[worst_k] / wide
            rows.append((f"{scene} {s}: hybrid over the single-ray kernel, worst size", f"{r:.2f}x ({worst_k}; "
                         f"wide {wide:.2f} Mrays/s)", ">= 1.0x", verdict(r, 1.0)))
            if s in ("primary", "shadow"):
                pk = max(hybrids, key=hybrids.get)
                r = hybrids[pk] / wide
                rows.append((f"{scene} {s}: packets over the single-ray kernel", f"{r:.2f}x ({pk})", ">= 2.0x",
                             verdict(r, 2.0)))

    rvt_dir = os.path.join(args.rays, "render-vs-trace")
    sh(["target/release/raystream", "bench", "--render-vs-trace", "scenes/conference.toml", "--reps",
        str(args.rounds), "--clock", "cpu", "--out", rvt_dir])
    rvt = json.load(open(os.path.join(rvt_dir, "render-vs-trace.json")))
    for row in rvt["rows"]:
        rows.append((f"conference render {row['mode']}: render over trace-only on its own rays",
                     f"{row['kept']:.2f} ({row['kernel']})", f">= {row['kept_target']:.2f}",
                     verdict(row["kept"], row["kept_target"])))
        rows.append((f"conference render {row['mode']}, one core", f"{row['render_mrays']:.2f} Mrays/s",
                     f">= {row['render_target_mrays']:.0f} Mrays/s",
                     verdict(row["render_mrays"], row["render_target_mrays"])))
    raw["render-vs-trace"] = rvt["rows"]

    scaling = None
    if args.scaling:
        out = sh([sys.executable, "scripts/thread_scaling.py", "--rounds", "3", "--width", "1024", "--height", "768",
                  "--rays", dirs["conference"]])
        scaling = out
        for line in out.splitlines():
            m = re.match(r"\| ((?:render|trace) [^|]*?) \|.*?\*\*([0-9.]+)x\*\*", line)
            if m:
                r = float(m.group(2))
                rows.append((f"2 threads over 1: {m.group(1)}", f"{r:.2f}x (wall, medians)", ">= 1.9x",
                             verdict(r, 1.9)))

    load1 = load()
    met = sum(1 for r in rows if r[3] == "met")
    lines = [
        "# Issue 8's targets, measured",
        "",
        "<!-- Regenerate: python3 scripts/targets.py" + (" --scaling" if args.scaling else "")
        + f" --rounds {args.rounds} -->",
        "",
        f"{started:%Y-%m-%d %H:%M} UTC, commit {commit}{' (with uncommitted changes)' if dirty else ''}, {cpu} "
        f"({os.cpu_count()} cores), ISA {isa}, default `cargo build --release` (no RUSTFLAGS; run-time ISA dispatch), "
        f"one thread, thread CPU time, medians of {args.rounds} interleaved rounds; load average {load0:.2f} before, "
        f"{load1:.2f} after. Kernels: `wide` is the single-ray BVH8 kernel, `hybrid N w{WIDTH} at {SINGLE_AT}` the "
        f"packet kernel on N-ray squares of pixels ({WIDTH} rays per register, single rays from {SINGLE_AT} active "
        "rays down); Embree 3 (Debian's libembree 3.13, high-quality build) in its single-ray and stream modes, and "
        "obvhs 0.4's CWBVH, on the same rays in the same order. The ray sets are the Embree harness's "
        "(`../shared/anchors/embree-rays`, 786,432 rays each).",
        "",
        f"**{met} of {len(rows)} met.**",
        "",
        "| target | measured | goal | verdict |",
        "|---|---|---|---|",
    ]
    lines += [f"| {a} | {b} | {c} | {'**met**' if d == 'met' else d} |" for a, b, c, d in rows]
    lines += ["", "Every kernel's answers are checked against the single-ray kernel bit for bit before the figures "
              "are printed (wide_packets and the render-vs-trace replay stop otherwise)."]
    text = "\n".join(lines) + "\n"
    with open(args.out, "w") as f:
        f.write(text)
    with open(os.path.splitext(args.out)[0] + ".json", "w") as f:
        json.dump({"date": f"{started:%Y-%m-%dT%H:%MZ}", "commit": commit, "dirty": dirty, "cpu": cpu, "isa": isa,
                   "load": [load0, load1], "rounds": args.rounds,
                   "targets": [dict(zip(["target", "measured", "goal", "verdict"], r)) for r in rows],
                   "raw": raw, "scaling": scaling}, f, indent=1)
    print(text)


if __name__ == "__main__":
    main()
