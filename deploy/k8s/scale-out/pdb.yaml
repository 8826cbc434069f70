# Voluntary disruptions (node drains, cluster upgrades) take one pod at a
# time, whatever the HPA has scaled to, and the others keep serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: motioncost
      app.kubernetes.io/component: server
