#!/usr/bin/env bash
# Regenerates every DRT benchmark figure of docs/benchmarks.md in one go (issue 9 §7), with the default build
# (no RUSTFLAGS), from the repository root, ../shared beside it for the conference room:
#
#   bash scripts/bench_drt.sh            # about 15 minutes on one core of a quiet machine
#
# 1. `raystream bench --drt`: Tables 2 and 3 and Figure 7 (docs/bench-drt/drt-report.md, drt-results.json,
#    fig7_*.svg);
# 2. scripts/whitted_cost.py: the Whitted scenes before (main without distribution effects, commit 021bdad) and
#    after, render time and callgrind instruction counts (docs/bench-drt/whitted-cost.md);
# 3. the scenes' renders for the docs (docs/scenes/*.png).
set -euo pipefail
cd "$(dirname "$0")/.."
unset RUSTFLAGS
cargo build --release --quiet
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
./target/release/raystream bench --drt --out docs/bench-drt
python3 scripts/whitted_cost.py --old 021bdad --out docs/bench-drt/whitted-cost.md
mkdir -p docs/scenes
for s in poolhall rtrt conference-drt; do
  if ./target/release/raystream render "scenes/$s.toml" --width 480 --height 360 --spp 64 -q -o "docs/scenes/$s.png"; then
    echo "rendered docs/scenes/$s.png"
  else
    echo "skipped $s (see the error above)"
  fi
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
