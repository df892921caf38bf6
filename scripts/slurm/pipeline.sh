#!/usr/bin/env bash
# The partitioned geloc pipeline, one step per call (used by the SLURM array, the
# Kubernetes Indexed Job and test_local.sh; docs/SCALE.md):
#
#   pipeline.sh partition I N   ingest -> pairs mine -> build -> check of partition I/N
#                               into $WORK/part-I (stores/<ds>, pairs, train, qa)
#   pipeline.sh merge N         geloc merge of $WORK/part-0..N-1 into $WORK/merged
#   pipeline.sh single          the same stages without --partition into $WORK/single
#
# Environment:
#   WORK      shared output directory (every task reads and writes under it)   [required]
#   RAW       raw dataset roots: $RAW/<dataset> in its native layout            [required]
#   DATASETS  space-separated datasets, each optionally ":rule" for pairs mine
#             (covisibility | co3d | habitat), e.g. "megadepth co3d:co3d"      [required]
#   GELOC     the geloc binary                                                  [geloc]
#   SHARD_MB  view-store shard size in MiB (geloc ingest --shard-mb)            [256]
#   SHARD_BYTES  training-shard size in bytes (geloc build / merge build)       [268435456]
#   THREADS   worker threads per task (0 = all cores of the allocation)         [0]
#   QA_CONFIG optional QA config for geloc check / merge check
#
# Every step is idempotent: rerunning a killed step resumes it (ingest and build keep their
# completed shards), and rerunning a finished step rewrites the same bytes. A step writes
# $WORK/status/<step>.ok when it succeeded.
set -euo pipefail

: "${WORK:?set WORK to the shared output directory}"
: "${RAW:?set RAW to the directory holding RAW/<dataset>}"
: "${DATASETS:?set DATASETS, e.g. \"megadepth blendedmvs co3d:co3d\"}"
GELOC=${GELOC:-geloc}
SHARD_MB=${SHARD_MB:-256}
SHARD_BYTES=${SHARD_BYTES:-268435456}
THREADS=${THREADS:-0}
if [[ "$THREADS" != 0 ]]; then export RAYON_NUM_THREADS=$THREADS; fi
QA=()
if [[ -n "${QA_CONFIG:-}" ]]; then QA=(--config "$QA_CONFIG"); fi

log() { echo "[$(date -u +%H:%M:%S)] $*" >&2; }

# stages OUT PARTITION: the whole pipeline for one partition (or 0/1) into OUT.
stages() {
    local out=$1 part=$2 ds name rule code
    local stores=() tables=() pflag=(--partition "$part")
    # The single run passes no --partition at all (0/1 is the same, but be literal).
    [[ "$part" == 0/1 ]] && pflag=()
    for ds in $DATASETS; do
        name=${ds%%:*}
        rule=covisibility
        [[ "$ds" == *:* ]] && rule=${ds#*:}
        log "ingest $name ($part)"
        "$GELOC" ingest --dataset "$name" --root "$RAW/$name" --out "$out/stores/$name" \
            "${pflag[@]}" --threads "$THREADS" --shard-mb "$SHARD_MB" --quiet
        log "pairs mine $name ($part)"
        "$GELOC" pairs mine --store "$out/stores/$name" --out "$out/pairs" --rule "$rule" \
            "${pflag[@]}" >/dev/null
        stores+=(--store "$out/stores/$name")
    done
    for t in "$out"/pairs/*.parquet; do tables+=(--pairs "$t"); done
    log "build ($part)"
    "$GELOC" build "${stores[@]}" "${tables[@]}" --out "$out/train" "${pflag[@]}" \
        --shard-bytes "$SHARD_BYTES"
    log "check ($part)"
    code=0
    "$GELOC" check --shards "$out/train/manifest.json" --out "$out/qa" "${pflag[@]}" \
        "${QA[@]}" >/dev/null || code=$?
    # 1 = a QA gate is exceeded: reported (and re-evaluated on the merged table), not fatal.
    if [[ $code -ne 0 && $code -ne 1 ]]; then return "$code"; fi
}

merge() {
    local n=$1 i ds name parts=()
    for ((i = 0; i < n; i++)); do parts+=("$WORK/part-$i"); done
    local out="$WORK/merged"
    for ds in $DATASETS; do
        name=${ds%%:*}
        log "merge ingest $name"
        "$GELOC" merge ingest --out "$out/stores/$name" "${parts[@]/%//stores/$name}"
    done
    log "merge pairs"
    "$GELOC" merge pairs --out "$out/pairs" "${parts[@]/%//pairs}"
    log "merge build"
    "$GELOC" merge build --out "$out/train" --shard-bytes "$SHARD_BYTES" "${parts[@]/%//train}"
    log "merge check"
    local code=0
    "$GELOC" merge check --out "$out/qa" "${QA[@]}" "${parts[@]/%//qa}" >/dev/null || code=$?
    if [[ $code -ne 0 && $code -ne 1 ]]; then return "$code"; fi
}

mkdir -p "$WORK/status"
case "${1:-}" in
    partition)
        i=${2:?partition index}; n=${3:?partition count}
        rm -f "$WORK/status/part-$i.ok"
        stages "$WORK/part-$i" "$i/$n"
        touch "$WORK/status/part-$i.ok"
        ;;
    merge)
        n=${2:?partition count}
        for ((i = 0; i < n; i++)); do
            [[ -e "$WORK/status/part-$i.ok" ]] || { log "partition $i/$n did not finish"; exit 2; }
        done
        rm -f "$WORK/status/merge.ok"
        merge "$n"
        touch "$WORK/status/merge.ok"
        ;;
    single)
        rm -f "$WORK/status/single.ok"
        stages "$WORK/single" 0/1
        touch "$WORK/status/single.ok"
        ;;
    *)
        sed -n '2,14p' "$0" >&2
        exit 2
        ;;
esac
