#!/usr/bin/env bash
# End-to-end check of a split render through a real Slurm: one command.
#
#   jobs/slurm/check.sh [RAYSTREAM]        (as root; RAYSTREAM defaults to target/release/raystream)
#
# 1. Brings up a single-node Slurm with jobs/slurm/local-cluster.sh (installing slurm and munge if missing) unless
#    one is running, and stops it again at the end if it started it (KEEP_CLUSTER=1 keeps it).
# 2. Renders the default scene on this machine: the reference.
# 3. Submits it as an 8-task job array split by samples, waits for part 3 to start rendering, kills its raystream
#    process (kill -9, as the OOM killer or a crash would), and lets submit.sh have Slurm retry it; then checks that
#    the merged image is the reference byte for byte and that part 3 ran twice.
# 4. Does the same split by tiles (4 tasks), without a kill.
# Takes about 40 s on 2 cores (Slurm starts a task 2-3 s after a CPU frees). Exit status 0 when both match.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
exe=$(realpath "${1:-$root/target/release/raystream}")
[ -x "$exe" ] || { echo "check.sh: no raystream at $exe; build it: cargo build --release" >&2; exit 1; }
[ "$(id -u)" = 0 ] || { echo "check.sh: needs root, to run Slurm's daemons" >&2; exit 1; }
cluster=$root/jobs/slurm/local-cluster.sh
started=0
if ! sinfo -h -o %t 2>/dev/null | grep -qE '^(idle|mix|alloc)'; then
  "$cluster" install
  "$cluster" up
  started=1
fi
work=$(mktemp -d /tmp/raystream-slurm-check.XXXXXX)
cleanup() {
  [ "$started" = 1 ] && [ "${KEEP_CLUSTER:-0}" != 1 ] && "$cluster" down >/dev/null
  rm -rf "$work"
}
trap cleanup EXIT

# About 1.5 s of work per task on one core: long enough to kill a task while it renders.
render=(--width 320 --height 240 --spp 16)
start=$(date +%s)
"$exe" render "${render[@]}" -q -o "$work/single.exr"

# --- samples, with a killed task ---
"$root/jobs/slurm/submit.sh" -o "$work/samples" -n 8 -s samples -x "$exe" -- "${render[@]}" >"$work/submit.log" 2>&1 &
submit=$!
array=""
for _ in $(seq 100); do
  array=$(sed -n 's/^array \([0-9]*\) merge.*/\1/p' "$work/submit.log")
  [ -n "$array" ] && break
  sleep 0.1
done
[ -n "$array" ] || { cat "$work/submit.log" >&2; echo "check.sh: submit.sh printed no job id" >&2; exit 1; }
victim=""
for _ in $(seq 600); do
  # The running task's processes, as Slurm tracks them; the one that is raystream is the render.
  task=$(scontrol show job -o "${array}_3" 2>/dev/null | grep -o '^JobId=[0-9]*' | cut -d= -f2) || true
  for pid in $( [ -n "$task" ] && scontrol listpids "$task" 2>/dev/null | awk 'NR > 1 { print $1 }'); do
    if [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = raystream ]; then victim=$pid; fi
  done
  [ -n "$victim" ] && break
  sleep 0.1
done
[ -n "$victim" ] || { echo "check.sh: part 3 never started rendering" >&2; exit 1; }
kill -9 "$victim"
echo "killed part 3 (pid $victim) while it rendered"
if ! wait "$submit"; then
  cat "$work/submit.log" >&2
  echo "check.sh: the split render did not complete" >&2
  exit 1
fi
cat "$work/submit.log"
grep -q '^part 3 FAILED: ' "$work/submit.log" || { echo "check.sh: part 3 was not retried" >&2; exit 1; }
attempts=$(grep -c '^part 3/8 on ' "$work/samples/render-${array}_3.log")
[ "$attempts" = 2 ] || { echo "check.sh: part 3 ran $attempts times, not twice" >&2; exit 1; }
cmp "$work/single.exr" "$work/samples/image.exr"
echo "samples split, part 3 killed and retried: merged image identical to the single render"

# --- tiles ---
"$root/jobs/slurm/submit.sh" -o "$work/tiles" -n 4 -s tiles -x "$exe" -- "${render[@]}"
cmp "$work/single.exr" "$work/tiles/image.exr"
echo "tiles split: merged image identical to the single render"
echo "check.sh: both splits identical to the single render ($(($(date +%s) - start)) s)"
