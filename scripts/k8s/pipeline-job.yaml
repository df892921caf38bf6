# The partitioned geloc pipeline as a Kubernetes Indexed Job (docs/SCALE.md): completions =
# N partitions; pod i (JOB_COMPLETION_INDEX = i) runs
#   scripts/slurm/pipeline.sh partition i N
# (ingest -> pairs mine -> build -> check of the scenes with xxh3("<dataset>/<scene>") % N == i)
# into /work/part-i on the shared PVC. A failed or evicted pod is retried with the same index
# and resumes (completed shards are kept). Apply pvc.yaml first, then this, then merge-job.yaml
# once this Job is Complete:
#   kubectl apply -f pvc.yaml -f pipeline-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/geloc-partitions
#   kubectl apply -f merge-job.yaml
# Change N in BOTH `completions` and the N env var (and in merge-job.yaml).
apiVersion: batch/v1
kind: Job
metadata:
  name: geloc-partitions
spec:
  completionMode: Indexed
  completions: 8          # N
  parallelism: 8          # pods at once (<= N)
  backoffLimitPerIndex: 3 # retries of one partition (Kubernetes >= 1.29; else backoffLimit)
  maxFailedIndexes: 0
  template:
    metadata:
      labels: {app: geloc, stage: partition}
    spec:
      restartPolicy: Never
      containers:
        - name: geloc
          # An image with the geloc binary and this repository's scripts/ (e.g. built from
          # the repo with `cargo build --release`), bash and coreutils.
          image: registry.example.invalid/geloc:latest
          command: ["bash", "-c"]
          args:
            - exec /opt/geloc/scripts/slurm/pipeline.sh partition "$JOB_COMPLETION_INDEX" "$N"
          env:
            - {name: N, value: "8"}
            - {name: WORK, value: /work}
            - {name: RAW, value: /work/raw}
            - {name: DATASETS, value: "megadepth blendedmvs co3d:co3d habitat:habitat"}
            - {name: GELOC, value: /opt/geloc/bin/geloc}
            - {name: THREADS, value: "4"}
            - {name: SHARD_MB, value: "256"}
            - {name: SHARD_BYTES, value: "268435456"}
          resources:
            requests: {cpu: "4", memory: 8Gi}
            limits: {memory: 16Gi}
          volumeMounts:
            - {name: work, mountPath: /work}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: geloc-work}
