#!/bin/bash
#SBATCH --job-name=raystream-merge
#SBATCH --open-mode=append
# The merge of a split render: OUT/part-1.exr .. OUT/part-N.exr into IMAGE.
#
#   sbatch --dependency=afterok:<render array> merge.sbatch RAYSTREAM OUT N IMAGE
#
# `raystream merge` refuses parts that are missing, overlap or belong to another render, so a merge that
# succeeds wrote the image of the single-machine render.
set -euo pipefail
raystream=$1 out=$2 n=$3 image=$4
parts=()
for i in $(seq 1 "$n"); do parts+=("$out/part-$i.exr"); done
exec "$raystream" merge "${parts[@]}" -o "$image"
