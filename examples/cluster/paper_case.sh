#!/usr/bin/env bash
# One case of `twr study paper`: one Slurm array task or one HyperQueue task.
#
# Slurm passes the task's index (SLURM_ARRAY_TASK_ID, 1-based line of cases.txt),
# HyperQueue the case id itself (HQ_ENTRY, from `hq submit --each-line cases.txt`).
# The case file is written atomically; a task that is run again (a requeue, a resubmitted
# array) finds its file holding the same case and settings and does nothing.
#
# Environment (set by paper_slurm.sh / paper_hq.sh):
#   TWR         the twr binary (an absolute path every node can read)
#   OUT         the study folder: cases.txt in it, case files written to OUT/cases/
#   STUDY_ARGS  the study's options, exactly as given to --list (e.g. "--noise --seed 3");
#               they are recorded in every case file and the merge refuses mixed ones
#
#SBATCH --job-name=twr-paper
#SBATCH --cpus-per-task=1
#SBATCH --mem=1G
#SBATCH --time=00:15:00
set -euo pipefail

if [[ -n "${HQ_ENTRY:-}" ]]; then
    id="$HQ_ENTRY"
else
    id="$(sed -n "${SLURM_ARRAY_TASK_ID:?not a Slurm array task}p" "$OUT/cases.txt")"
fi
[[ -n "$id" ]] || { echo "no case for this task" >&2; exit 1; }

# One core per case: cases are independent and results do not depend on the thread
# count, so parallelism comes from the array, not from inside a case.
export RAYON_NUM_THREADS="${SLURM_CPUS_PER_TASK:-1}"

# The case id with '/' as '_' is the file name (ids hold no whitespace).
# shellcheck disable=SC2086  # STUDY_ARGS is a list of words on purpose
exec "$TWR" --quiet study paper $STUDY_ARGS --case "$id" --json "$OUT/cases/${id//\//_}.json"
