#!/bin/sh
# Figure 7's shutter-time sweep on the moving pool hall: box and primitive tests per ray and Mrays/s against the
# time the shutter stays open, ray-type policy against runs. Writes docs/motion/shutter-sweep.md, its JSON and
# fig7_shutter.svg (docs/motion.md quotes the table). Extra arguments go to `raystream bench`, e.g. --quick.
#
#   scripts/shutter_sweep.sh
set -e
cd "$(dirname "$0")/.."
cargo run --release --quiet -- bench --shutter-sweep scenes/motion/poolhall.toml --out docs/motion --clock cpu "$@"
