#!/usr/bin/env bash
# Submit a split render to Slurm: a job array of parts and a merge that depends on it. Then wait, and retry
# every task that fails or is killed, until the merge has written the image.
#
#   jobs/slurm/submit.sh -o OUT [-n PARTS] [-s samples|tiles] [-r RETRIES] [-x RAYSTREAM] [-i IMAGE] \
#     [--] [SCENE] [RENDER OPTIONS...]
#
#   -o OUT        folder for the parts, the logs and (by default) the image; created if missing
#   -n PARTS      number of parts, one array task each (default 8)
#   -s SPLIT      samples (default) or tiles
#   -r RETRIES    how many times one part may be retried (default 2)
#   -x RAYSTREAM  the raystream program (default: raystream on PATH)
#   -i IMAGE      the merged image (default OUT/image.exr)
#
# Prints `array J merge M`, a line per retry, and `merged IMAGE` at the end. Exit status 0 when the merge
# completed, 1 when a part failed more than RETRIES times or the merge failed (its log is named).
#
# Retrying, as ../shared/docs/schedulers.md found Slurm to behave: a failed task is requeued
# (`scontrol requeue`, then `StartTime=now`, since a requeued task otherwise waits about two minutes), or
# resubmitted as a one-task array if Slurm has forgotten it. The merge is submitted without
# --kill-on-invalid-dep, so when a task fails it stays pending; its `afterok` on the array can never be met again,
# so it is pointed at the tasks one by one, with the retried ones in place.
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
parts=8 split=samples retries=2 exe=raystream image="" out=""
usage() {
  sed -n '5,13p' "$0" >&2
  exit 2
}
while getopts "o:n:s:r:x:i:h" opt; do
  case $opt in
    o) out=$OPTARG ;;
    n) parts=$OPTARG ;;
    s) split=$OPTARG ;;
    r) retries=$OPTARG ;;
    x) exe=$OPTARG ;;
    i) image=$OPTARG ;;
    *) usage ;;
  esac
done
shift $((OPTIND - 1))
[ -n "$out" ] || usage
command -v sbatch >/dev/null || { echo "submit.sh: sbatch is missing: is this a Slurm submit host?" >&2; exit 1; }
exe=$(command -v "$exe") || { echo "submit.sh: no raystream program '$exe'" >&2; exit 1; }
mkdir -p "$out"
out=$(cd "$out" && pwd)
image=${image:-$out/image.exr}

array=$(sbatch --parsable --array="1-$parts" --output="$out/render-%A_%a.log" \
  "$here/render.sbatch" "$exe" "$out" "$parts" "$split" "$@")
merge=$(sbatch --parsable --dependency="afterok:$array" --output="$out/merge-%j.log" \
  "$here/merge.sbatch" "$exe" "$out" "$parts" "$image")
echo "array $array merge $merge"

declare -A job_of tries # the array job each part now runs in; how often it was retried
for i in $(seq 1 "$parts"); do job_of[$i]=$array; done

state_of() { scontrol show job -o "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | head -n1 | cut -d= -f2; }

# "TASK STATE" for every finished or running task of the arrays in play (pending ranges such as 3-8 are skipped).
task_states() {
  printf '%s\n' "${job_of[@]}" | sort -u | while read -r job; do
    scontrol show job -o "$job" 2>/dev/null |
      sed -n 's/.*ArrayJobId=\([0-9]*\) ArrayTaskId=\([0-9]*\) .*JobState=\([A-Z_]*\).*/\1 \2 \3/p'
  done
}

while :; do
  sleep 1
  case $(state_of "$merge") in
    COMPLETED)
      echo "merged $image"
      exit 0
      ;;
    FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | DEADLINE | BOOT_FAIL)
      echo "submit.sh: the merge (job $merge) failed; see $out/merge-$merge.log" >&2
      exit 1
      ;;
    "")
      echo "submit.sh: Slurm has no record of the merge (job $merge)" >&2
      exit 1
      ;;
  esac
  retried=0
  while read -r job task state; do
    [ "${job_of[$task]}" = "$job" ] || continue # an attempt that was already replaced
    case $state in
      FAILED | CANCELLED | TIMEOUT | NODE_FAIL | OUT_OF_MEMORY | BOOT_FAIL | DEADLINE | PREEMPTED) ;;
      *) continue ;;
    esac
    n=${tries[$task]:-0}
    if [ "$n" -ge "$retries" ]; then
      echo "submit.sh: part $task ended $state after $((n + 1)) attempts; giving up (log: $out/render-${array}_$task.log)" >&2
      scancel "$merge"
      exit 1
    fi
    tries[$task]=$((n + 1))
    if scontrol requeue "${job}_$task" 2>/dev/null; then
      scontrol update jobid="${job}_$task" StartTime=now
      echo "part $task $state: requeued (retry $((n + 1)) of $retries)"
    else
      job_of[$task]=$(sbatch --parsable --array="$task" --output="$out/render-%A_%a.log" \
        "$here/render.sbatch" "$exe" "$out" "$parts" "$split" "$@")
      echo "part $task $state: resubmitted as job ${job_of[$task]} (retry $((n + 1)) of $retries)"
    fi
    retried=1
  done < <(task_states)
  if [ "$retried" = 1 ]; then
    deps=""
    for i in $(seq 1 "$parts"); do deps+=":${job_of[$i]}_$i"; done
    scontrol update jobid="$merge" dependency="afterok$deps"
  fi
done
