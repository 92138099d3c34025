#!/usr/bin/env python3
"""How much do the Mrays/s of `raystream bench --drt` move from one run to the next? Reads the drt-results.json
of several runs of the same command and writes, per configuration, the median over the runs of each run's median
Mrays/s, with the slowest and fastest run, as a Markdown table.

    for i in 1 2 3; do ./target/release/raystream bench --drt --width 64 --out /tmp/drt-$i; done
    python3 scripts/drt_repeat.py /tmp/drt-*/drt-results.json --out docs/bench-drt/repeat-runs.md

The work counters do not move between runs (the script checks that box tests per configuration agree), only the
timings do.
"""

import argparse
import json
import statistics
import sys


def key(m):
    return (m["scene"], m["mode"].upper(), m["variant"] or "–", m["spp"], m["policy"], m["packet"], m["layout"])


def box_tests(m):
    return sum(r.get("box_tests", 0) for r in m["stats"].get("records", []))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="drt-results.json of each run")
    ap.add_argument("--out", required=True)
    ap.add_argument("--note", default="", help="a line on the machine and its load, put under the title")
    args = ap.parse_args()
    runs = [json.load(open(p)) for p in args.results]
    settings = {json.dumps(r["settings"], sort_keys=True) for r in runs}
    if len(settings) != 1:
        sys.exit("the runs were made with different settings")
    table, order = {}, []
    for run in runs:
        for m in run["results"]["measurements"]:
            k = key(m)
            if k not in table:
                table[k] = {"mrays": [], "box": set(), "rays": m["rays"]}
                order.append(k)
            table[k]["mrays"].append(m["mrays_per_s"])
            table[k]["box"].add(box_tests(m))
    if any(len(v["box"]) != 1 for v in table.values()):
        sys.exit("the work counters differ between runs: not the same code or settings")
    commits = sorted({r["machine"]["commit"][:7] for r in runs})
    md = ["# raystream bench --drt: Mrays/s over repeated runs", ""]
    md.append(f"Made by `python3 scripts/drt_repeat.py` from {len(runs)} runs of `raystream bench --drt` with the "
              f"settings `{settings.pop()}` at commit(s) {', '.join(commits)}; the work counters of every "
              "configuration are identical in all runs.")
    if args.note:
        md += ["", args.note]
    md += ["", "*median*: the median over the runs of each run's median Mrays/s; *range*: the slowest and the fastest "
           "run; *spread*: fastest / slowest.", ""]
    md += ["| scene | mode | variant | spp | policy | packet | layout | rays | median Mrays/s | range | spread |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for k in order:
        v = table[k]["mrays"]
        lo, hi = min(v), max(v)
        md.append("| " + " | ".join(str(x) for x in k) + f" | {table[k]['rays']} | {statistics.median(v):.3f} | "
                  f"{lo:.3f}–{hi:.3f} | {hi / lo:.2f} |")
    md.append("")
    with open(args.out, "w") as f:
        f.write("\n".join(md))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
