#!/usr/bin/env bash
# `twr study paper` on a Slurm cluster: one array task per case, then a merge job that
# writes OUT/paper.json, byte for byte what `twr study paper --json` writes on one
# machine. Run on a login node:
#
#   TWR=/path/to/twr OUT=$SCRATCH/paper STUDY_ARGS="--noise" examples/cluster/paper_slurm.sh
#
# Extra sbatch options (partition, account) go in SBATCH_ARGS, e.g.
# SBATCH_ARGS="--partition=short --account=lab42". Running the script again resubmits
# the array; cases already done are skipped in milliseconds.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
TWR="${TWR:-$(command -v twr)}"
OUT="${OUT:-$PWD/paper-study}"
STUDY_ARGS="${STUDY_ARGS:-}"
# shellcheck disable=SC2206  # word lists on purpose
sbatch_args=(${SBATCH_ARGS:-})
mkdir -p "$OUT/cases" "$OUT/logs"

# The case list, for exactly these settings (one id a line).
# shellcheck disable=SC2086
"$TWR" study paper $STUDY_ARGS --list > "$OUT/cases.txt"
n="$(wc -l < "$OUT/cases.txt")"
echo "$n cases listed in $OUT/cases.txt"

export TWR OUT STUDY_ARGS
array="$(sbatch --parsable "${sbatch_args[@]}" --array="1-$n" \
    --output="$OUT/logs/case_%a.out" --export=ALL "$here/paper_case.sh")"
echo "array job $array: $n tasks"

# The merge runs once every task has succeeded; it refuses missing, duplicated or
# mixed cases, naming them (then resubmit: finished cases are skipped).
merge="$(sbatch --parsable "${sbatch_args[@]}" --dependency="afterok:$array" \
    --job-name=twr-paper-merge --cpus-per-task=1 --mem=1G --time=00:05:00 \
    --output="$OUT/logs/merge.out" \
    --wrap="'$TWR' study merge '$OUT/cases' --json '$OUT/paper.json' --force")"
echo "merge job $merge writes $OUT/paper.json"
