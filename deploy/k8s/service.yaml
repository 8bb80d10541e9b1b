# In-cluster address of the server replicas: http://gearbox-diag/ (port 80) -> container port
# 8080 (named `http`). Only ready pods (GET /ready 200) receive traffic.
apiVersion: v1
kind: Service
metadata:
  name: gearbox-diag
  labels:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: gearbox-diag
    app.kubernetes.io/component: server
  ports:
    - name: http
      protocol: TCP
      port: 80
      targetPort: http
