#!/usr/bin/env bash
# One partition of the geloc pipeline per array task (docs/SCALE.md). Submit with
# submit.sh, which sets the array size to N and queues merge.sbatch after it:
#   sbatch --array=0-$((N-1)) --export=ALL,N=$N pipeline.sbatch
# Task i runs `pipeline.sh partition i N`: ingest -> pairs mine -> build -> check of the
# scenes with xxh3("<dataset>/<scene>") % N == i, into $WORK/part-i on shared storage.
# A preempted or failed task is simply resubmitted (--requeue): every stage resumes.
#SBATCH --job-name=geloc-part
#SBATCH --cpus-per-task=2
#SBATCH --mem=4G
#SBATCH --requeue
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
: "${N:?export N (number of partitions)}"
: "${SLURM_ARRAY_TASK_ID:?submit as an array job (--array=0-N-1)}"
export THREADS=${THREADS:-${SLURM_CPUS_PER_TASK:-0}}
exec "${GELOC_SCRIPTS:-$(dirname "$0")}/pipeline.sh" partition "$SLURM_ARRAY_TASK_ID" "$N"
