#!/bin/bash
#SBATCH --job-name=raystream-render
#SBATCH --cpus-per-task=1
#SBATCH --open-mode=append
# One task of a split render: part $SLURM_ARRAY_TASK_ID of N, written to OUT/part-I.exr.
#
#   sbatch --array=1-N render.sbatch RAYSTREAM OUT N SPLIT [SCENE] [RENDER OPTIONS...]
#
# SPLIT is samples or tiles. Everything after it goes to `raystream render` unchanged, the same for every task.
# The part count is an argument, not SLURM_ARRAY_TASK_COUNT, so a task resubmitted on its own
# (sbatch --array=I) renders the same part. The part is written atomically: a killed task leaves no part behind.
# submit.sh submits this array with its merge and retries failed tasks.
set -euo pipefail
raystream=$1 out=$2 n=$3 split=$4
shift 4
i=${SLURM_ARRAY_TASK_ID:?run this through sbatch --array}
echo "part $i/$n on $(hostname -s), attempt $((${SLURM_RESTART_COUNT:-0} + 1))"
# As many render threads as CPUs Slurm gave the task: it does not pin the task, so every core would be used.
exec "$raystream" render "$@" --part "$i/$n" --split "$split" --threads "${SLURM_CPUS_PER_TASK:-1}" \
  -o "$out/part-$i.exr"
