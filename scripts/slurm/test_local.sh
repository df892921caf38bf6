#!/usr/bin/env bash
# End-to-end test of the SLURM workflow on this machine (docs/SCALE.md), as root:
#  1. installs Debian's slurm-wlm and munge (apt-get, non-interactive; skipped when present),
#  2. writes a single-node slurm.conf (this host, no cgroup plugins: proctrack/linuxproc,
#     task/none) and a munge key, starts munged, slurmctld and slurmd (reused if running),
#  3. synthesizes a small raw set (3 datasets, 10 scenes), submits the partitioned pipeline
#     as a job array of N tasks plus the dependent merge job (submit.sh), waits for them,
#  4. runs the same pipeline on this machine without --partition and compares every file
#     of the merged result with it: prints OK, or the differing files and exits 1.
#
#   sudo scripts/slurm/test_local.sh [N=3] [WORK=/tmp/geloc-slurm-test]
# Environment: GELOC (binary; default: cargo build of this repo), KEEP_DAEMONS=1 to leave
# the daemons running (by default the ones this script started are stopped at the end).
set -euo pipefail
N=${1:-3}
WORK=${2:-/tmp/geloc-slurm-test}
repo=$(cd "$(dirname "$0")/../.." && pwd)
here="$repo/scripts/slurm"
t0=$(date +%s)
log() { echo "[test_local $(($(date +%s) - t0))s] $*"; }
[[ $(id -u) -eq 0 ]] || { echo "run as root (it installs packages and starts daemons)" >&2; exit 2; }

# 1. packages
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
    log "installing slurm-wlm and munge"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -q >/dev/null
    apt-get install -y -q --no-install-recommends slurm-wlm munge >/dev/null
else
    log "slurm-wlm and munge already installed"
fi
log "$(slurmctld -V)"

# 2. configuration and daemons
host=$(hostname -s)
cpus=$(nproc)
mem=$(awk '/MemTotal/ {print int($2 / 1024 * 0.8)}' /proc/meminfo)
conf_dir=/etc/slurm
mkdir -p "$conf_dir" /var/spool/slurmctld /var/spool/slurmd /var/log/slurm /run/munge
cat > "$conf_dir/slurm.conf" <<CONF
# written by geloc scripts/slurm/test_local.sh: one node, no cgroups, no accounting
ClusterName=geloc-local
SlurmctldHost=$host
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
StateSaveLocation=/var/spool/slurmctld
SlurmdSpoolDir=/var/spool/slurmd
SlurmctldPidFile=/run/slurmctld.pid
SlurmdPidFile=/run/slurmd.pid
SlurmctldLogFile=/var/log/slurm/slurmctld.log
SlurmdLogFile=/var/log/slurm/slurmd.log
SchedulerType=sched/backfill
MinJobAge=3600
NodeName=$host CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=debug Nodes=$host Default=YES MaxTime=INFINITE State=UP OverSubscribe=YES
CONF
log "wrote $conf_dir/slurm.conf (node $host, $cpus CPUs, $mem MB)"

alive() { [[ -s "$1" ]] && kill -0 "$(cat "$1")" 2>/dev/null; }
started=()
if [[ ! -s /etc/munge/munge.key ]]; then
    dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
fi
chown munge:munge /etc/munge/munge.key /run/munge && chmod 400 /etc/munge/munge.key
if ! alive /run/munge/munged.pid; then
    runuser -u munge -- /usr/sbin/munged
    started+=(/run/munge/munged.pid)
    log "started munged"
fi
munge -n | unmunge >/dev/null && log "munge works"
if ! alive /run/slurmctld.pid; then
    slurmctld
    started+=(/run/slurmctld.pid)
    log "started slurmctld"
else
    scontrol reconfigure || true
fi
if ! alive /run/slurmd.pid; then
    slurmd
    started+=(/run/slurmd.pid)
    log "started slurmd"
fi
stop_daemons() {
    [[ "${KEEP_DAEMONS:-0}" == 1 ]] && return
    local p
    for p in "${started[@]}"; do
        if alive "$p"; then kill "$(cat "$p")" && log "stopped $(basename "$p" .pid)"; fi
    done
}
trap stop_daemons EXIT
for _ in $(seq 60); do
    state=$(sinfo -h -n "$host" -o %T 2>/dev/null || true)
    [[ "$state" == idle* || "$state" == mixed* ]] && break
    [[ "$state" == down* || "$state" == drain* ]] && scontrol update nodename="$host" state=resume || true
    sleep 1
done
log "node $host is ${state:-unknown}"
[[ "$state" == idle* || "$state" == mixed* ]] || { tail -20 /var/log/slurm/slurmd.log; exit 1; }

# 3. data and the partitioned pipeline as a job array
if [[ -z "${GELOC:-}" ]]; then
    log "building geloc"
    (cd "$repo" && cargo build -q -p geloc)
    GELOC="${CARGO_TARGET_DIR:-$HOME/.cache/geloc/target}/debug/geloc"
fi
export GELOC WORK RAW="$WORK/raw" DATASETS="blendedmvs staticthings3d habitat"
export SHARD_MB=1 SHARD_BYTES=600000 THREADS=1
rm -rf "$WORK"
mkdir -p "$WORK"
scenes=(4 3 3)
i=0
for ds in $DATASETS; do
    "$GELOC" synth --layout "$ds" --scenes "${scenes[$i]}" --frames 4 --width 512 --height 384 \
        --seed 3 --out "$RAW/$ds" >/dev/null
    i=$((i + 1))
done
log "synthesized $DATASETS (10 scenes) in $RAW"
read -r array merge_job < <("$here/submit.sh" "$N")
log "submitted array job $array (tasks 0-$((N - 1))) and merge job $merge_job (afterok)"
while squeue -h -j "$array,$merge_job" 2>/dev/null | grep -q .; do sleep 2; done
log "jobs finished:"
for j in "$array" "$merge_job"; do
    scontrol show job "$j" 2>/dev/null | grep -oE "JobId=[0-9]+ ArrayJobId=[0-9]+ ArrayTaskId=[0-9]+|JobId=[0-9]+ JobName=[^ ]+|JobState=[A-Z]+ Reason=[^ ]+|ExitCode=[0-9:]+" \
        | paste -sd' ' | sed 's/^/  /' || true
done
for ((i = 0; i < N; i++)); do
    [[ -e "$WORK/status/part-$i.ok" ]] || { log "partition task $i failed"; cat "$WORK"/logs/*_"$i".out; exit 1; }
done
[[ -e "$WORK/status/merge.ok" ]] || { log "merge job failed"; cat "$WORK"/logs/geloc-merge-*.out; exit 1; }
log "partition outputs: $(du -sh "$WORK"/part-* | awk '{print $2 "=" $1}' | paste -sd' ')"

# 4. the single-machine run and the comparison
"$here/pipeline.sh" single 2> "$WORK/logs/single.log"
log "single-machine run done"
files=$(cd "$WORK/single" && find . -type f | sort)
if diff -r "$WORK/single" "$WORK/merged" >"$WORK/diff.txt" 2>&1; then
    log "OK: merged result of $N SLURM array tasks is byte-identical to the single run" \
        "($(echo "$files" | wc -l) files, $(du -sb "$WORK/single" | cut -f1) bytes)"
    echo "$files" | sed 's/^/  /'
else
    log "MISMATCH between $WORK/single and $WORK/merged:"
    cat "$WORK/diff.txt"
    exit 1
fi
