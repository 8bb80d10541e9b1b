# Training from the generated shards (job-generate.yaml, which must have completed) into the
# model store. `gearbox-diag train` writes the model to incoming/ first; the script then reads
# the version from the training report and moves the file to versions/<version>.model, the
# registry of `default` (a rename within the volume, so the server never sees half a file).
# The new version is NOT activated: do that through the admin API (docs/deploy.md).
#
#   kubectl create -f deploy/k8s/job-train.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/gearbox-diag-train
#   kubectl logs job/gearbox-diag-train | tail -n 1      # the version
#
# Not part of kustomization.yaml (see there). Delete the finished Job before running it again.
apiVersion: batch/v1
kind: Job
metadata:
  name: gearbox-diag-train
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: train
spec:
  completions: 1
  parallelism: 1
  backoffLimit: 2
  activeDeadlineSeconds: 14400
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gearbox-diag
        app.kubernetes.io/component: train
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
        - name: train
          image: gearbox-diag:latest
          imagePullPolicy: IfNotPresent
          command: ["bash", "-c"]
          args:
            - |
              set -euo pipefail
              store=/var/lib/gearbox-diag/models
              mkdir -p "$store/incoming" "$store/versions"
              gearbox-diag train \
                --config /usr/share/gearbox-diag/models/default.toml \
                --dataset "$store/shards/default" \
                --output "$store/incoming/default.model" \
                --report "$store/incoming/default.report.json" \
                --quiet
              # The report starts {"model": {"name": ..., "version": ...}: the first "version".
              version=$(sed -n 's/^ *"version": *"\([^"]*\)".*/\1/p;T;q' "$store/incoming/default.report.json")
              case $version in
                '' | .* | *[!A-Za-z0-9._-]*) echo "no model version in the training report" >&2; exit 1 ;;
              esac
              mv "$store/incoming/default.report.json" "$store/incoming/$version.report.json"
              mv "$store/incoming/default.model" "$store/versions/$version.model"
              echo "trained version $version (not active): $store/versions/$version.model"
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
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
