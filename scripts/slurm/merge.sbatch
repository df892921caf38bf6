#!/usr/bin/env bash
# Merge job of the partitioned geloc pipeline: runs after every array task succeeded
# (submit.sh queues it with --dependency=afterok:<array job>) and writes $WORK/merged,
# byte-identical to a single-machine run (docs/SCALE.md).
#SBATCH --job-name=geloc-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=2G
#SBATCH --output=%x-%j.out
set -euo pipefail
: "${N:?export N (number of partitions)}"
exec "${GELOC_SCRIPTS:-$(dirname "$0")}/pipeline.sh" merge "$N"
