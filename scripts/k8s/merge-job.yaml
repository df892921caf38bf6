# Merge step of the partitioned geloc pipeline (docs/SCALE.md): after the Indexed Job
# geloc-partitions is Complete, combines /work/part-0..N-1 into /work/merged with
# `geloc merge ingest|pairs|build|check`; the result is byte-identical to a single-machine
# run. It refuses to start if a partition's status/part-<i>.ok marker is missing.
apiVersion: batch/v1
kind: Job
metadata:
  name: geloc-merge
spec:
  backoffLimit: 2
  template:
    metadata:
      labels: {app: geloc, stage: merge}
    spec:
      restartPolicy: Never
      containers:
        - name: geloc
          image: registry.example.invalid/geloc:latest
          command: ["bash", "-c"]
          args: ['exec /opt/geloc/scripts/slurm/pipeline.sh merge "$N"']
          env:
            - {name: N, value: "8"}
            - {name: WORK, value: /work}
            - {name: RAW, value: /work/raw}
            - {name: DATASETS, value: "megadepth blendedmvs co3d:co3d habitat:habitat"}
            - {name: GELOC, value: /opt/geloc/bin/geloc}
            - {name: SHARD_BYTES, value: "268435456"}
          resources:
            requests: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: work, mountPath: /work}
      volumes:
        - name: work
          persistentVolumeClaim: {claimName: geloc-work}
