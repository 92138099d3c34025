#!/usr/bin/env python3
"""Tables and plots of refit against rebuild, from the CSVs examples/refit_rebuild.rs writes.

Reads DIR/bunny.csv, DIR/conference.csv and DIR/policy.csv; writes DIR/refit.svg (per frame: refit and rebuild
time, SAH cost ratio, trace speed of both trees) and replaces the text between the markers
`<!-- refit-tables:begin -->` and `<!-- refit-tables:end -->` in the Markdown file given (docs/refit.md) with the
per-frame tables, the policy sweep and the break-even. No dependencies beyond Python 3 (the SVG is written by hand).

    python3 scripts/refit_plot.py docs/refit docs/refit.md
"""

import csv
import os
import sys


def read(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def panel(x0, y0, w, h, title, xs, series, ylabel, log=False):
    """One line chart as SVG elements; series: list of (label, colour, values)."""
    import math

    vals = [v for _, _, s in series for v in s if v > 0 or not log]
    lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
    if log:
        lo, hi = math.log10(lo), math.log10(hi)
    else:
        lo = min(lo, 0.0) if lo > 0 and lo < 0.5 * hi else lo
    if hi == lo:
        hi = lo + 1.0
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    f = (lambda v: math.log10(v)) if log else (lambda v: v)
    X = lambda i: x0 + 50 + (w - 60) * (i - xs[0]) / max(1, xs[-1] - xs[0])
    Y = lambda v: y0 + h - 30 - (h - 55) * (f(v) - lo) / (hi - lo)
    out = [f'<rect x="{x0}" y="{y0}" width="{w}" height="{h}" fill="white" stroke="#ccc"/>',
           f'<text x="{x0 + w / 2}" y="{y0 + 16}" text-anchor="middle" font-size="13">{title}</text>',
           f'<text x="{x0 + 12}" y="{y0 + h / 2}" font-size="11" transform="rotate(-90 {x0 + 12} {y0 + h / 2})" '
           f'text-anchor="middle">{ylabel}</text>']
    for k in range(5):
        t = lo + (hi - lo) * k / 4
        v = 10 ** t if log else t
        yy = y0 + h - 30 - (h - 55) * k / 4
        out.append(f'<line x1="{x0 + 50}" x2="{x0 + w - 10}" y1="{yy}" y2="{yy}" stroke="#eee"/>')
        out.append(f'<text x="{x0 + 46}" y="{yy + 4}" font-size="10" text-anchor="end">{v:.3g}</text>')
    for i in xs[:: max(1, len(xs) // 6)]:
        out.append(f'<text x="{X(i)}" y="{y0 + h - 14}" font-size="10" text-anchor="middle">{i}</text>')
    out.append(f'<text x="{x0 + w - 10}" y="{y0 + h - 3}" font-size="10" text-anchor="end">frame</text>')
    for k, (label, colour, s) in enumerate(series):
        pts = " ".join(f"{X(i):.1f},{Y(v):.1f}" for i, v in zip(xs, s) if v > 0 or not log)
        out.append(f'<polyline points="{pts}" fill="none" stroke="{colour}" stroke-width="2"/>')
        out.append(f'<text x="{x0 + 60}" y="{y0 + 32 + 13 * k}" font-size="11" fill="{colour}">{label}</text>')
    return out


def svg(anims, path):
    w, h = 330, 220
    els = []
    for row, (name, rows) in enumerate(anims):
        xs = [int(r["frame"]) for r in rows]
        g = lambda k: [float(r[k]) for r in rows]
        y = row * (h + 10)
        els += panel(0, y, w, h, f"{name}: time per frame", xs,
                     [("refit", "#1f77b4", [v * 1e3 for v in g("refit_s")]),
                      ("rebuild + collapse", "#d62728", [v * 1e3 for v in g("rebuild_s")])], "ms", log=True)
        els += panel(w + 10, y, w, h, f"{name}: SAH cost, refit / fresh build", xs,
                     [("SAH ratio", "#2ca02c", g("sah_ratio")),
                      ("trace time ratio", "#9467bd", [1 / v for v in g("speed_ratio")])], "ratio")
        els += panel(2 * (w + 10), y, w, h, f"{name}: trace speed (wide kernel, 1 thread)", xs,
                     [("refit tree", "#1f77b4", g("mrays_refit")),
                      ("fresh build", "#d62728", g("mrays_rebuild"))], "Mrays/s")
    W, H = 3 * (w + 10), len(anims) * (h + 10)
    with open(path, "w") as f:
        f.write(f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif">\n')
        f.write("\n".join(els))
        f.write("\n</svg>\n")


def breakeven(rows):
    """Per frame: rays per frame above which rebuilding this frame beats refitting it (ignoring later frames)."""
    out = []
    for r in rows:
        t_refit, t_rebuild = float(r["refit_s"]), float(r["rebuild_s"])
        va, vb = float(r["mrays_refit"]) * 1e6, float(r["mrays_rebuild"]) * 1e6
        gain = 1 / va - 1 / vb  # seconds per ray the fresh tree saves
        out.append((t_rebuild - t_refit) / gain if gain > 0 else float("inf"))
    return out


def tables(anims, policy):
    md = []
    for name, rows in anims:
        be = breakeven(rows)
        md.append(f"**{name}** (one thread, thread CPU time, median of the rounds):\n")
        md.append("| frame | refit ms | rebuild ms | SAH refit | SAH fresh | SAH ratio | Mrays/s refit | Mrays/s fresh "
                  "| trace time ratio | break-even rays/frame |")
        md.append("|---|---|---|---|---|---|---|---|---|---|")
        for r, b in zip(rows, be):
            bs = "never" if b == float("inf") or b < 0 else f"{b / 1e6:.2f} M"
            md.append(f"| {r['frame']} | {float(r['refit_s']) * 1e3:.2f} | {float(r['rebuild_s']) * 1e3:.1f} | "
                      f"{float(r['sah_refit']):.2f} | {float(r['sah_rebuild']):.2f} | {float(r['sah_ratio']):.3f} | "
                      f"{float(r['mrays_refit']):.3f} | {float(r['mrays_rebuild']):.3f} | "
                      f"{1 / float(r['speed_ratio']):.3f} | {bs} |")
        md.append("")
    md.append("**The update policy** over the same animations (frames 1 to the last), per frame: `Bvh::update` "
              "at each SAH-ratio threshold, then the camera's rays traced; the last columns scale the trace time "
              "to 1 M and 4 M rays per frame (same speed per ray):\n")
    md.append("| animation | threshold | rebuilds | update ms | trace ms | total ms | total at 1 M rays | "
              "total at 4 M rays |")
    md.append("|---|---|---|---|---|---|---|---|")
    rays = {name: int(rows[0]["rays"]) if "rays" in rows[0] else None for name, rows in anims}
    for p in policy:
        u, t = float(p["update_s"]), float(p["trace_s"])
        n = rays.get(p["animation"]) or 1
        at = lambda m: (u + t * m / n) * 1e3
        md.append(f"| {p['animation']} | {p['threshold']} | {p['rebuilds']} | {u * 1e3:.2f} | {t * 1e3:.2f} | "
                  f"{(u + t) * 1e3:.2f} | {at(1e6):.0f} | {at(4e6):.0f} |")
    return "\n".join(md) + "\n"


def main():
    d, doc = sys.argv[1], sys.argv[2]
    anims = [(n, read(os.path.join(d, f"{n}.csv"))) for n in ("bunny", "conference")]
    policy = read(os.path.join(d, "policy.csv"))
    svg(anims, os.path.join(d, "refit.svg"))
    text = open(doc).read()
    begin, end = "<!-- refit-tables:begin -->", "<!-- refit-tables:end -->"
    i, j = text.index(begin) + len(begin), text.index(end)
    open(doc, "w").write(text[:i] + "\n" + tables(anims, policy) + text[j:])


if __name__ == "__main__":
    main()
