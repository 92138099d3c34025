#!/usr/bin/env bash
# What splitting a render costs: N parts rendered one after another as separate processes (as N farm tasks would
# run them, each loading the scene and building the BVH), plus the merge, against one render of the same image.
# Every process runs single-threaded (--threads 1), so CPU time is the machine time a farm would bill.
#
#   jobs/measure-overhead.sh [-r REPS] [-n "1 2 8 32"] [-s "samples tiles"] [-x RAYSTREAM] [--] [SCENE] [OPTIONS...]
#
# Prints a Markdown table of medians over REPS repetitions (default 3): CPU seconds of all parts plus the merge,
# the overhead against the single render's CPU seconds, the scene load + BVH build summed over the parts (from the
# render summaries), the slowest part against the mean part (how unevenly the work splits), and the merge's CPU
# seconds. The last row renders all parts of the largest N in one process (--part 1-N/N), loading the scene once.
# docs/scale-out.md shows its output, with the command and machine.
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
reps=3 counts="1 2 8 32" splits="samples tiles" exe=$root/target/release/raystream
while getopts "r:n:s:x:" opt; do
  case $opt in
    r) reps=$OPTARG ;;
    n) counts=$OPTARG ;;
    s) splits=$OPTARG ;;
    x) exe=$OPTARG ;;
    *) sed -n '6p' "$0" >&2; exit 2 ;;
  esac
done
shift $((OPTIND - 1))
work=$(mktemp -d /tmp/raystream-overhead.XXXXXX)
trap 'rm -rf "$work"' EXIT

# Runs raystream with the given arguments, single-threaded; appends "cpu wall load+build render" to $work/runs.
TIMEFORMAT='%U %S %R'
run() {
  { time "$exe" "$@" --threads 1 >"$work/out" 2>"$work/err"; } 2>"$work/time" || { cat "$work/err" >&2; exit 1; }
  read -r user sys wall <"$work/time"
  read -r load build render < <(awk '$1 == "load" || $1 == "build" || $1 == "render" { v[$1] = $2 }
    END { print v["load"] + 0, v["build"] + 0, v["render"] + 0 }' "$work/out")
  echo "$user $sys $wall $load $build $render" | awk '{ printf "%.3f %.3f %.3f %.3f\n", $1 + $2, $3, $4 + $5, $6 }'
}

median() { sort -g | awk '{ v[NR] = $1 } END { print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

max_n=0
for n in $counts; do [ "$n" -gt "$max_n" ] && max_n=$n; done
: >"$work/results"
for rep in $(seq "$reps"); do
  read -r cpu _ fixed _ < <(run render "$@" -o "$work/single.exr")
  echo "single 1 $cpu 0 $fixed 1 0" >>"$work/results"
  for split in $splits; do
    for n in $counts; do
      : >"$work/parts"
      files=()
      for i in $(seq "$n"); do
        run render "$@" --part "$i/$n" --split "$split" -o "$work/part-$i.exr" >>"$work/parts"
        files+=("$work/part-$i.exr")
      done
      { time "$exe" merge "${files[@]}" -o "$work/merged.exr" -q; } 2>"$work/time"
      merge=$(awk '{ print $1 + $2 }' "$work/time")
      cmp -s "$work/single.exr" "$work/merged.exr" || { echo "measure: $split/$n merged differs from single" >&2; exit 1; }
      # Sum of CPU, sum of load+build, slowest render against the mean render.
      awk -v sp="$split" -v n="$n" -v merge="$merge" '{ cpu += $1; fixed += $3; r[NR] = $4; sum += $4 }
        END { max = 0; for (i in r) if (r[i] > max) max = r[i];
              printf "%s %d %.3f %.3f %.3f %.3f %.3f\n", sp, n, cpu + merge, 0, fixed, (sum > 0 ? max / (sum / NR) : 1), merge }' \
        "$work/parts" >>"$work/results"
      rm -f "${files[@]}"
    done
  done
  read -r cpu _ fixed _ < <(run render "$@" --part "1-$max_n/$max_n" -o "$work/all.exr")
  echo "one-process $max_n $cpu 0 $fixed 1 0" >>"$work/results"
  echo "repetition $rep of $reps done" >&2
done

single=$(awk '$1 == "single" { print $3 }' "$work/results" | median)
echo "| split | N | CPU s, parts + merge | overhead | load + build s (wall), all parts | slowest part / mean | merge CPU s |"
echo "|---|---:|---:|---:|---:|---:|---:|"
printf '| single render | 1 | %.2f | - | %.2f | - | - |\n' "$single" \
  "$(awk '$1 == "single" { print $5 }' "$work/results" | median)"
for split in $splits one-process; do
  for n in $counts; do
    rows=$(awk -v s="$split" -v n="$n" '$1 == s && $2 == n' "$work/results")
    [ -n "$rows" ] || continue
    col() { echo "$rows" | awk -v c="$1" '{ print $c }' | median; }
    cpu=$(col 3)
    label=$split
    [ "$split" = one-process ] && label="samples, all parts in one process"
    printf '| %s | %d | %.2f | %+.1f%% | %.2f | %.2f | %.3f |\n' "$label" "$n" "$cpu" \
      "$(awk -v a="$cpu" -v b="$single" 'BEGIN { print (a / b - 1) * 100 }')" "$(col 5)" "$(col 6)" "$(col 7)"
  done
done
