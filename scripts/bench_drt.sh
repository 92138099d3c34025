#!/usr/bin/env bash
# Regenerates every DRT benchmark figure of docs/benchmarks.md in one go (issue 9 §7), with the default build
# (no RUSTFLAGS), from the repository root, ../shared beside it for the conference room:
#
#   bash scripts/bench_drt.sh                 # width 128 (the bench's default): about an hour on a loaded 2-vCPU VM
#   bash scripts/bench_drt.sh --width 64      # what docs/benchmarks.md shows: about 15 minutes
#
# Arguments go to `raystream bench --drt` (packets on the hybrid SIMD kernel and single rays on the BVH8 single-ray
# kernel by default; `--clock cpu` for the render threads' CPU time on a shared machine). Steps:
# 1. `raystream bench --drt`: Tables 2 and 3 and Figure 7 (docs/bench-drt/drt-report.md, drt-results.json,
#    fig7_*.svg);
# 2. scripts/whitted_cost.py: the Whitted scenes with the binary of 1155df0 (main before distribution ray tracing)
#    and this tree's:
#    render time and callgrind instruction counts (docs/bench-drt/whitted-cost.md);
# 3. the scenes' renders for the docs (docs/scenes/*.png).
set -euo pipefail
cd "$(dirname "$0")/.."
unset RUSTFLAGS
cargo build --release --quiet
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
./target/release/raystream bench --drt --out docs/bench-drt "$@"
python3 scripts/whitted_cost.py --old 1155df0 --out docs/bench-drt/whitted-cost.md
mkdir -p docs/scenes
for s in poolhall rtrt conference-drt; do
  if ./target/release/raystream render "scenes/$s.toml" --width 320 --height 240 --spp 32 -q -o "docs/scenes/$s.png"; then
    echo "rendered docs/scenes/$s.png"
  else
    echo "skipped $s (see the error above)"
  fi
done
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
