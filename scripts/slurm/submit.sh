#!/usr/bin/env bash
# Submit the partitioned geloc pipeline to SLURM: an array of N partition tasks and a merge
# job that depends on all of them (docs/SCALE.md).
#
#   WORK=/shared/geloc RAW=/shared/raw DATASETS="megadepth co3d:co3d" GELOC=/shared/bin/geloc \
#       scripts/slurm/submit.sh 16 [extra sbatch options...]
#
# Prints "<array job id> <merge job id>". Environment (WORK, RAW, DATASETS, GELOC, SHARD_MB,
# SHARD_BYTES, THREADS, QA_CONFIG) is passed to the jobs; see pipeline.sh.
set -euo pipefail
n=${1:?usage: submit.sh N [sbatch options...]}
shift
here=$(cd "$(dirname "$0")" && pwd)
: "${WORK:?}" "${RAW:?}" "${DATASETS:?}"
mkdir -p "$WORK/logs"
export N=$n GELOC_SCRIPTS=$here
# sbatch copies the batch script to a spool directory, so the scripts are located through
# GELOC_SCRIPTS (shared storage) rather than $0.
array=$(sbatch --parsable --array="0-$((n - 1))" --export=ALL --chdir="$WORK/logs" "$@" \
    "$here/pipeline.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency="afterok:$array" --kill-on-invalid-dep=yes \
    --export=ALL --chdir="$WORK/logs" "$@" "$here/merge.sbatch")
merge=${merge%%;*}
echo "$array $merge"
