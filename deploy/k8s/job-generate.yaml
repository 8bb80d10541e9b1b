# Dataset generation, 4 shards in parallel: an Indexed Job gives each pod its shard index in
# JOB_COMPLETION_INDEX (0..3), which `gearbox-diag generate` reads; --shards must equal
# `completions`. Every shard is written under shards/default/ in the model store (pvc.yaml).
#
#   kubectl create -f deploy/k8s/job-generate.yaml
#   kubectl wait --for=condition=complete --timeout=1h job/gearbox-diag-generate
#
# Not part of kustomization.yaml (see there). A Job's pod template cannot be changed: delete the
# finished Job before running it again (`kubectl delete job gearbox-diag-generate`).
apiVersion: batch/v1
kind: Job
metadata:
  name: gearbox-diag-generate
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: generate
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  backoffLimit: 4
  activeDeadlineSeconds: 7200
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gearbox-diag
        app.kubernetes.io/component: generate
    spec:
      restartPolicy: Never
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: generate
          image: gearbox-diag:latest
          imagePullPolicy: IfNotPresent
          # The recipe is the shipped default one, copied into the image by the Dockerfile.
          args:
            - generate
            - --config
            - /usr/share/gearbox-diag/models/default.toml
            - --shards
            - "4"
            - --out
            - /var/lib/gearbox-diag/models/shards/default
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: models
              mountPath: /var/lib/gearbox-diag/models
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: models
          persistentVolumeClaim:
            claimName: gearbox-diag-models
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
