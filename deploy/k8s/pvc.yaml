# The model store: the registry (`active`, `versions/`, `named/`), uploaded `datasets/`, retrain
# job records (`jobs/`), and the generation shards (`shards/`) and training output (`incoming/`)
# of the Jobs. Every server replica and every Job pod mounts it at the image's model directory,
# /var/lib/gearbox-diag/models, so it must be ReadWriteMany (NFS, CephFS, EFS, Azure Files,
# Filestore...): the cluster's default StorageClass is used unless storageClassName is set.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gearbox-diag-models
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: model-store
spec:
  accessModes:
    - ReadWriteMany
  volumeMode: Filesystem
  resources:
    requests:
      storage: 5Gi
  # storageClassName: nfs-client
