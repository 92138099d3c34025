#!/usr/bin/env python3
"""Does a disabled effect cost nothing? Renders the Whitted scenes with an old raystream (default: 1155df0, main's
last commit before distribution ray tracing) and with this tree's, and writes a Markdown report:

- render time (the `render` line of `raystream render`, BVH build and loading excluded), one thread, 1 spp, in
  interleaved pairs (old, new, old, new, ...; the order flips every pair), medians and the median of per-pair
  ratios; the machine's load average before and after;
- instructions executed by the render alone (valgrind --tool=callgrind: a render at WxH minus a render of the same
  scene at 1x1, so loading and building the BVH, identical in both, cancel), which do not depend on the load;
- whether the images are identical bit for bit (EXR files compared byte for byte).

Both binaries are built in release mode with the default build (no RUSTFLAGS): the old one from `git archive OLD`
into target/whitted-cost/ (kept, so reruns are quick), the new one as target/release/raystream.

    python3 scripts/whitted_cost.py --old 1155df0 --out docs/bench-drt/whitted-cost.md
"""

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = ["scenes/whitted.toml", "scenes/glass_and_metal.toml", "scenes/bunny.toml", "scenes/conference.toml"]


def run(cmd, **kw):
    return subprocess.run(cmd, check=True, capture_output=True, text=True, **kw)


def build_old(rev):
    """Builds raystream at `rev` in target/whitted-cost/src-REV and returns the binary's path."""
    full = run(["git", "rev-parse", rev], cwd=ROOT).stdout.strip()
    base = os.path.join(ROOT, "target", "whitted-cost")
    src = os.path.join(base, f"src-{full[:12]}")
    if not os.path.isdir(src):
        os.makedirs(base, exist_ok=True)
        with tempfile.NamedTemporaryFile(suffix=".tar") as tar:
            subprocess.run(["git", "archive", "--format=tar", "-o", tar.name, full], cwd=ROOT, check=True)
            with tarfile.open(tar.name) as t:
                t.extractall(src)
    env = dict(os.environ)
    env.pop("RUSTFLAGS", None)
    env["CARGO_TARGET_DIR"] = os.path.join(base, "target")
    print(f"building {rev} ({full[:12]}) ...", file=sys.stderr)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=src, env=env, check=True)
    return os.path.join(base, "target", "release", "raystream"), full


def build_new():
    env = dict(os.environ)
    env.pop("RUSTFLAGS", None)
    env.pop("CARGO_TARGET_DIR", None)
    print("building this tree ...", file=sys.stderr)
    subprocess.run(["cargo", "build", "--release", "--quiet"], cwd=ROOT, env=env, check=True)
    head = run(["git", "rev-parse", "HEAD"], cwd=ROOT).stdout.strip()
    dirty = run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT).stdout.strip()
    return os.path.join(ROOT, "target", "release", "raystream"), head + (" (with uncommitted changes)" if dirty else "")


def render_seconds(binary, scene, width, height, out):
    r = run([binary, "render", scene, "--width", str(width), "--height", str(height), "--spp", "1",
             "--threads", "1", "-o", out], cwd=ROOT)
    m = re.search(r"^render\s+([0-9.]+) s", r.stdout, re.M)
    if not m:
        sys.exit(f"no `render ... s` line in the summary of {binary} on {scene}:\n{r.stdout}")
    return float(m.group(1))


def instructions(binary, scene, width, height, tmp):
    out = os.path.join(tmp, "cg.out")
    r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", binary, "render", scene,
                        "--width", str(width), "--height", str(height), "--spp", "1", "--threads", "1", "-q",
                        "-o", os.path.join(tmp, "cg.png")], cwd=ROOT, capture_output=True, text=True, check=True)
    m = re.search(r"Collected\s*:\s*([0-9]+)", r.stderr)
    return int(m.group(1))


def loadavg():
    try:
        return open("/proc/loadavg").read().split()[:3]
    except OSError:
        return ["?", "?", "?"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", default="1155df0",
                    help="the revision to compare with (default: 1155df0, main before distribution ray tracing)")
    ap.add_argument("--reps", type=int, default=7, help="timed pairs per scene (default 7)")
    ap.add_argument("--width", type=int, default=320, help="timed image width (height keeps 4:3)")
    ap.add_argument("--cg-width", type=int, default=96, help="callgrind image width (height keeps 4:3)")
    ap.add_argument("--no-callgrind", action="store_true", help="skip the instruction counts")
    ap.add_argument("--out", default="docs/bench-drt/whitted-cost.md")
    args = ap.parse_args()

    old, old_rev = build_old(args.old)
    new, new_rev = build_new()
    have_valgrind = shutil.which("valgrind") is not None and not args.no_callgrind
    rows, notes = [], []
    load_before = loadavg()
    with tempfile.TemporaryDirectory() as tmp:
        for scene in SCENES:
            probe = subprocess.run([new, "render", scene, "--width", "8", "--height", "6", "-q", "-o",
                                    os.path.join(tmp, "probe.png")], cwd=ROOT, capture_output=True, text=True)
            if probe.returncode != 0:
                notes.append(f"`{scene}` skipped: {probe.stderr.strip().splitlines()[-1]}")
                continue
            w, h = args.width, args.width * 3 // 4
            exr = {b: os.path.join(tmp, f"{k}.exr") for k, b in (("old", old), ("new", new))}
            times = {old: [], new: []}
            for rep in range(args.reps):
                order = (old, new) if rep % 2 == 0 else (new, old)
                for b in order:
                    times[b].append(render_seconds(b, scene, w, h, exr[b]))
            same = open(exr[old], "rb").read() == open(exr[new], "rb").read()
            ratios = [n / o for o, n in zip(times[old], times[new])]
            row = {
                "scene": scene, "size": f"{w}x{h}", "old": statistics.median(times[old]),
                "new": statistics.median(times[new]), "ratio": statistics.median(ratios),
                "lo": min(ratios), "hi": max(ratios), "same": same,
            }
            if have_valgrind:
                cw, ch = args.cg_width, args.cg_width * 3 // 4
                counts = {}
                for b in (old, new):
                    counts[b] = instructions(b, scene, cw, ch, tmp) - instructions(b, scene, 1, 1, tmp)
                row.update(cg_size=f"{cw}x{ch}", cg_old=counts[old], cg_new=counts[new],
                           cg_ratio=counts[new] / counts[old])
            rows.append(row)
            print(f"{scene}: {row}", file=sys.stderr)
    load_after = loadavg()

    md = ["# A disabled effect costs nothing: Whitted scenes, before and after distribution ray tracing", ""]
    md.append(f"Generated by `python3 scripts/whitted_cost.py --old {args.old} --reps {args.reps}`.")
    md.append("")
    md.append(f"- old: `{old_rev[:12]}` (`{args.old}`); new: `{new_rev[:12]}`{new_rev[40:]}")
    md.append("- both release builds with the default build (no RUSTFLAGS); one thread; 1 spp; render time only "
              "(the summary's `render` line: no loading, no BVH build)")
    md.append(f"- load average (1, 5, 15 min) before: {' '.join(load_before)}; after: {' '.join(load_after)} "
              f"on {os.cpu_count()} logical cores (the machine is shared)")
    md.append(f"- {args.reps} timed pairs per scene, interleaved (old, new; then new, old; ...); *ratio* is the "
              "median of the per-pair ratios new / old, with the smallest and largest pair")
    if have_valgrind:
        md.append("- *instructions*: valgrind callgrind's count for a render at the size given minus a render of the "
                  "same scene at 1x1 (loading and the BVH build cancel), so the render loop's own work; it does not "
                  "depend on the machine's load")
    for n in notes:
        md.append(f"- {n}")
    md.append("")
    head = "| scene | image | old (s) | new (s) | ratio new/old | pair range | same image bit for bit |"
    sep = "|---|---|---|---|---|---|---|"
    if have_valgrind:
        head += " callgrind image | instructions old | instructions new | ratio |"
        sep += "---|---|---|---|"
    md += [head, sep]
    for r in rows:
        line = (f"| {r['scene']} | {r['size']} | {r['old']:.3f} | {r['new']:.3f} | **{r['ratio']:.3f}x** | "
                f"{r['lo']:.2f}–{r['hi']:.2f} | {'yes' if r['same'] else '**no**'} |")
        if have_valgrind:
            line += f" {r['cg_size']} | {r['cg_old']:,} | {r['cg_new']:,} | **{r['cg_ratio']:.4f}x** |"
        md.append(line)
    md.append("")
    out = os.path.join(ROOT, args.out)
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out, "w") as f:
        f.write("\n".join(md))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
