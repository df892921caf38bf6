# Shared storage for the partitioned geloc pipeline (docs/SCALE.md): every pod of the
# Indexed Job and the merge Job mounts it at /work. It needs ReadWriteMany (NFS, CephFS,
# Lustre, EFS, Filestore, ...): POSIX rename within a directory, no file locking.
# Layout: /work/raw/<dataset> (input, written once), /work/part-<i>/ (one per index),
# /work/merged/ (the merge), /work/status/ (*.ok markers), /work/bin/geloc (optional).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: geloc-work
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 500Gi
  # storageClassName: nfs-client
