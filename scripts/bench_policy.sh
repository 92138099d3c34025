#!/usr/bin/env bash
# Regenerates the policy figures of docs/benchmarks.md on the SIMD kernels (issue 8 §4, the paper's Table 1 and
# Figures 6 and 8) in one go, with the default build (no RUSTFLAGS: run-time SIMD dispatch), from the repository
# root with ../shared beside it for the conference room:
#
#   bash scripts/bench_policy.sh                                  # conference room at 256x192, 3 reps, CPU clock
#   WIDTH=512 OUT=docs/bench-simd-512 bash scripts/bench_policy.sh # at 512x384 (about 4x longer)
#
# Packets are traced with the hybrid kernel (SIMD packets over the BVH8, ray by ray once few rays remain), the
# single-ray baseline with the wide kernel (the BVH8 one ray at a time), both on the widest SIMD path the CPU has;
# one thread; CPU time of the render's worker thread (on a shared machine the wall clock also counts the time the
# thread waited for a core). Other arguments go to `raystream bench` (not --width or --out: use WIDTH and OUT). The load average is printed
# before and after: write it next to every figure.
set -euo pipefail
cd "$(dirname "$0")/.."
unset RUSTFLAGS
cargo build --release --quiet
mkdir -p bench-conf  # the mesh path in the scene file is relative to its folder, so a folder beside scenes/
cp scenes/conference.toml bench-conf/
echo "load before: $(cut -d' ' -f1-3 /proc/loadavg)"
./target/release/raystream bench --scenes bench-conf --width "${WIDTH:-256}" --reps 3 --clock cpu \
    --kernel hybrid --single-kernel wide --out "${OUT:-docs/bench-simd}" "$@"
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
