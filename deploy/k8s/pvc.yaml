# The store: one redb file, written by one pod (ReadWriteOnce).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: motioncost-data
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  accessModes: ["ReadWriteOnce"]
  resources:
    requests:
      storage: 10Gi
