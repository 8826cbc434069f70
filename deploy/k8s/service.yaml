# gRPC for callers, and /metrics for Prometheus (a ServiceMonitor selects
# this Service by label and scrapes the port named "metrics").
apiVersion: v1
kind: Service
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
      protocol: TCP
      appProtocol: http
