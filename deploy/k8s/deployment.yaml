# The HTTP server (`gearbox-diag serve`), 3 replicas behind service.yaml, scaled by hpa.yaml.
#
# Stopping a pod, in order (all within terminationGracePeriodSeconds, counted from the start):
#   1. preStop sleeps 5 s while the pod leaves the Service's endpoints; it still serves normally.
#   2. SIGTERM: /ready answers 503 at once and a running retrain job is cancelled; the listener
#      stays open for --drain-delay-s 5.
#   3. The listener closes; in-flight requests get --shutdown-timeout-s 20, then the process exits.
# 5 + 5 + 20 = 30 s, so the grace is 35 s (raise it with either flag, or SIGKILL cuts requests).
# The preStop sleep and --drain-delay-s are kept equal: change both together.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gearbox-diag
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: server
spec:
  # The HPA (hpa.yaml) owns the count once it runs; 3 is also its minimum.
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: gearbox-diag
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gearbox-diag
        app.kubernetes.io/component: server
    spec:
      terminationGracePeriodSeconds: 35
      automountServiceAccountToken: false
      securityContext:
        # The image's user and group `gearbox` (Dockerfile). fsGroup makes the volume writable by
        # it where the storage driver applies fsGroup; otherwise chown the share to 10001:10001.
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: gearbox-diag
          # Built locally (docs/deploy.md) and loaded into the cluster's nodes: never pulled.
          image: gearbox-diag:latest
          imagePullPolicy: IfNotPresent
          # The image's entrypoint is `gearbox-diag`. Every flag also has a GEARBOX_* variable
          # (docs/api.md, "Configuration"); the image already sets JSON logs and
          # GEARBOX_ADDR_FILE=/tmp/gearbox-diag.addr.
          args:
            - serve
            - --addr
            - 0.0.0.0:8080
            - --model-dir
            - /var/lib/gearbox-diag/models
            # One diagnosis worker per CPU of the limit below.
            - --workers
            - "2"
            - --drain-delay-s
            - "5"
            - --shutdown-timeout-s
            - "20"
          env:
            # Turns the admin API on (retrain, activate, datasets); with it set, the server checks
            # at start-up that the model directory can be written and exits 2 if not.
            - name: GEARBOX_ADMIN_TOKEN
              valueFrom:
                secretKeyRef:
                  name: gearbox-diag-admin
                  key: token
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          startupProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            httpGet:
              path: /ready
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "5"]
          # README.md, "Limits and memory": resident memory is bounded by about 15 MB +
          # --body-buffer-bytes (128 MiB) + 100 MB per worker, 350 MB with 2 workers; measured
          # peaks 210 MB under stress. A retrain job (--train-threads 1) runs inside the server
          # too, hence the 1 GiB limit.
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # The only place the server writes, besides the address file in /tmp.
            - name: models
              mountPath: /var/lib/gearbox-diag/models
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: models
          persistentVolumeClaim:
            claimName: gearbox-diag-models
        # GEARBOX_ADDR_FILE (a few bytes, for the image's own HEALTHCHECK) under a read-only root.
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 1Mi
