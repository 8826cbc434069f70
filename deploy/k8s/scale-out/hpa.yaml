# More pods under CPU load (cost maps and graph builds are CPU-bound),
# measured against the pods' CPU request (1 core). Needs the cluster's
# metrics API (metrics-server).
#
# maxReplicas times --store-pool (8) is the most PostgreSQL connections
# motioncost opens: 80 here, under PostgreSQL's default max_connections of
# 100 with room for other clients. Raise max_connections before raising
# either.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: motioncost
  minReplicas: 3
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
