# Scales the server between 3 and 10 replicas on CPU: the target is 70 % of the pods' CPU
# request (1 CPU each in deployment.yaml), averaged over the pods. Needs metrics-server.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: gearbox-diag
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: gearbox-diag
  minReplicas: 3
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
