#!/usr/bin/env python3
"""The paper's open questions (which packet size; when packets stop paying) from the counters of one
`raystream bench` run: reads its results.json and prints Markdown tables.

    python3 scripts/policy_answers.py docs/bench-simd/results.json [--scene conference] [--out FILE]

Per ray type (all depths) and configuration: box and primitive tests per ray, occupancy (rays a packet carries into
a node it visits, over the packet size, over packet node visits only: the hybrid's single-ray steps are not packet
visits), traversal ns per ray (the counted render's stage clock: wall clock, so noisy on a loaded machine) and the
share of the counted render spent in traversal. Then occupancy and box tests per ray by depth, ray type policy.
"""

import argparse
import json
import sys

TYPES = ["primary", "shadow", "reflection", "refraction"]


def per_type(m, depth=None):
    out = {}
    for r in m["stats"]["records"]:
        if depth is not None and r["depth"] != depth:
            continue
        t = out.setdefault(r["ray_type"], {k: 0 for k in r if isinstance(r[k], int) and k != "depth"})
        for k in t:
            t[k] += r[k]
    return out


def fmt(t):
    rays = max(t["rays"], 1)
    occ = t["active_lanes"] / t["lane_slots"] if t["lane_slots"] else None
    return (t["box_tests"] / rays, t["prim_tests"] / rays, occ, t["traverse_ns"] / rays)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("results")
    ap.add_argument("--scene", default="conference")
    ap.add_argument("--out")
    a = ap.parse_args()
    d = json.load(open(a.results))
    ms = [m for m in d["measurements"] if m["scene"] == a.scene]
    if not ms:
        sys.exit(f"no measurement of {a.scene} in {a.results}")
    lines = []
    for mode in ["RCS", "WRT"]:
        rows = [m for m in ms if m["mode"].upper() == mode]
        if not rows:
            continue
        lines.append(f"\n**{a.scene}, {mode}, {rows[0]['width']}x{rows[0]['height']}** (box / prim tests per ray, "
                     "occupancy, traversal ns per ray)\n")
        present = [k for k in TYPES if any(per_type(m).get(k, {}).get("rays", 0) for m in rows)]
        lines.append("| configuration | kernel | Mrays/s | " + " | ".join(present) + " |")
        lines.append("|---|---|---:|" + "---|" * len(present))
        for m in rows:
            if m["policy"] == "single" and m["packet"] != "1x1":
                continue
            pt = per_type(m)
            cells = []
            for k in present:
                b, p, occ, ns = fmt(pt[k])
                o = f"{occ:.2f}" if occ is not None else "–"
                cells.append(f"{b:.1f} / {p:.1f} / {o} / {ns:.0f}")
            name = "single rays" if m["packet"] == "1x1" else f"{m['policy']} {m['packet']}"
            lines.append(f"| {name} | {m['kernel']} | {m['mrays_per_s']:.3f} | " + " | ".join(cells) + " |")
    wrt = [m for m in ms if m["mode"].upper() == "WRT" and m["policy"] == "ray-type"]
    if wrt:
        deepest = max(r["depth"] for m in wrt for r in m["stats"]["records"])
        lines.append(f"\n**{a.scene}, WRT, ray type: occupancy (box tests per ray) by depth**\n")
        lines.append("| packet | ray type | " + " | ".join(f"depth {d}" for d in range(deepest + 1)) + " |")
        lines.append("|---|---|" + "---|" * (deepest + 1))
        for m in wrt:
            for k in TYPES:
                cells = []
                for dep in range(deepest + 1):
                    t = per_type(m, dep).get(k)
                    if not t or not t["rays"]:
                        cells.append("")
                        continue
                    b, _, occ, _ = fmt(t)
                    cells.append(f"{occ:.2f} ({b:.0f})" if occ is not None else f"– ({b:.0f})")
                if any(cells):
                    lines.append(f"| {m['packet']} | {k} | " + " | ".join(cells) + " |")
    text = "\n".join(lines).lstrip("\n") + "\n"
    print(text)
    if a.out:
        with open(a.out, "w") as f:
            f.write(text)


if __name__ == "__main__":
    main()
