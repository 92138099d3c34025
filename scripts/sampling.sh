#!/bin/sh
# docs/sampling.md's figures in one command: RMSE against spp for the independent, stratified (interleaved) and
# Sobol' samplers, on analytic integrands and on the distribution scenes against tests/data/refs, and their cost.
# Writes docs/sampling/results.md and results.csv (examples/sampling.rs), then docs/sampling/rmse.png when
# matplotlib can be had: from the system's python3, or from a venv it makes in target/plot-venv (pip install
# matplotlib; skipped, with a note, when that fails).
set -eu
cd "$(dirname "$0")/.."
out=docs/sampling
cargo run --release --example sampling -- "$out"
py=python3
if ! $py -c 'import matplotlib' 2>/dev/null; then
    if [ ! -x target/plot-venv/bin/python ] || ! target/plot-venv/bin/python -c 'import matplotlib' 2>/dev/null; then
        python3 -m venv target/plot-venv && target/plot-venv/bin/pip install -q matplotlib || true
    fi
    py=target/plot-venv/bin/python
fi
if $py -c 'import matplotlib' 2>/dev/null; then
    $py scripts/sampling_plot.py "$out/results.csv" "$out/rmse.png"
else
    echo "no matplotlib: $out/rmse.png not drawn (the tables are in $out/results.md)" >&2
fi
