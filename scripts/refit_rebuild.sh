#!/bin/sh
# Regenerates docs/refit.md's tables and docs/refit/refit.svg: refit against rebuild over a twisting bunny and a
# cloth sweeping through the conference room (examples/refit_rebuild.rs), then scripts/refit_plot.py.
# Needs ../shared/scenes (the bunny and the conference room). Extra arguments go to the example
# (--frames N, --rounds N, --size WxH).
set -e
cd "$(dirname "$0")/.."
cargo run --release --example refit_rebuild -- --out docs/refit "$@"
python3 scripts/refit_plot.py docs/refit docs/refit.md
