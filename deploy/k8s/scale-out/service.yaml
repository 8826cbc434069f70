# Two Services over the same pods, because gRPC runs over HTTP/2: a client
# opens one connection and sends every call over it, so a plain ClusterIP
# Service (kube-proxy balances TCP connections) pins each client to one pod
# and balances connections, not calls.
#
# - motioncost-headless (clusterIP: None): its DNS name returns one record
#   per ready pod, for clients that balance calls themselves:
#   target dns:///motioncost-headless.NS.svc.cluster.local:50051 with the
#   round_robin policy (service config
#   {"loadBalancingConfig": [{"round_robin": {}}]}). A client sees pods
#   added later (a scale-up) when it resolves the name again.
# - motioncost (ClusterIP): one address, for clients behind a proxy that
#   balances per request (Envoy, or a mesh such as Linkerd), and for
#   clients that make few calls (the CLI).
#
# Only the ClusterIP Service carries the metrics port, so the
# ServiceMonitor (deploy/k8s/monitoring/) scrapes each pod once.
apiVersion: v1
kind: Service
metadata:
  name: motioncost-headless
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  # Records only for ready pods: a pod still starting, or draining after
  # SIGTERM, is left out of the answers.
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
---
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
