# For the Prometheus Operator: scrapes the Service's port named "metrics".
# A ServiceMonitor is a custom resource, which kubernetes-validate has no
# schema for and a cluster without the operator rejects, so it sits outside
# deploy/k8s/*.yaml, which CI validates and `kubectl apply -f deploy/k8s/`
# applies:
#
#   kubectl apply -f deploy/k8s/monitoring/servicemonitor.yaml
apiVersion: monitoring.coreos.com/v1
kind: ServiceMonitor
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
spec:
  selector:
    matchLabels:
      app.kubernetes.io/name: motioncost
      app.kubernetes.io/component: server
  endpoints:
    - port: metrics
      path: /metrics
      interval: 30s
