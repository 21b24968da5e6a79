#!/usr/bin/env bash
# `twr study paper` through HyperQueue: a task array with one task per line of the case
# list, then the merge. HyperQueue packs the tasks onto whatever workers it has (started
# by hand or by `hq alloc add slurm ...`). Run where `hq` reaches its server:
#
#   TWR=/path/to/twr OUT=$SCRATCH/paper STUDY_ARGS="--noise" examples/cluster/paper_hq.sh
#
# Running the script again resubmits the array; cases already done are skipped.
set -euo pipefail

here="$(cd "$(dirname "$0")" && pwd)"
TWR="${TWR:-$(command -v twr)}"
OUT="${OUT:-$PWD/paper-study}"
STUDY_ARGS="${STUDY_ARGS:-}"
mkdir -p "$OUT/cases" "$OUT/logs"

# shellcheck disable=SC2086
"$TWR" study paper $STUDY_ARGS --list > "$OUT/cases.txt"
echo "$(wc -l < "$OUT/cases.txt") cases listed in $OUT/cases.txt"

# Each task gets its case id in HQ_ENTRY; one core each; --wait returns when all are
# done (non-zero if any failed, and then there is nothing to merge yet).
hq submit --name=twr-paper --each-line="$OUT/cases.txt" --cpus=1 \
    --env "TWR=$TWR" --env "OUT=$OUT" --env "STUDY_ARGS=$STUDY_ARGS" \
    --stdout="$OUT/logs/case_%{TASK_ID}.out" --stderr="$OUT/logs/case_%{TASK_ID}.err" \
    --wait -- bash "$here/paper_case.sh"

"$TWR" study merge "$OUT/cases" --json "$OUT/paper.json" --force
