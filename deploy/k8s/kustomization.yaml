# The long-lived resources of gearbox-diag: `kubectl apply -k deploy/k8s` (docs/deploy.md).
#
# Not listed, on purpose:
# - job-generate.yaml and job-train.yaml: Kubernetes has no ordering between Jobs, and training
#   must start only once every generation shard is written. Apply them one after the other
#   (`kubectl create -f deploy/k8s/job-generate.yaml`, wait, then job-train.yaml).
# - secret.example.yaml: a placeholder token. Create the real Secret with kubectl instead
#   (docs/deploy.md); the Deployment does not start without it.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - pvc.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
