# Several replicas over one PostgreSQL database (the URL is in the
# motioncost-store Secret, secret.yaml here). The pods keep nothing of their
# own: clips, classes, graphs and cost maps are in PostgreSQL, so any pod
# can be replaced at any time and a rolling update never drops below the
# replica count (maxUnavailable 0, one extra pod at a time). Each pod keeps
# its own in-memory map cache (--cache-mb) in front of the database.
#
# This replaces the single-node deploy/k8s/deployment.yaml (same name and
# labels): apply one or the other in a namespace, with the tokens Secret
# from deploy/k8s/secret.yaml:
#
#   kubectl apply -n NS -f deploy/k8s/secret.yaml -f deploy/k8s/scale-out/
#
# Samples: every replica runs without --no-samples, like the single node.
# The import happens only into a store with no classes, so on an empty
# database the replicas that start together each import the same records
# (uploads are idempotent: a clip's id is its content hash) and the graph
# builds are shared through leases; on a database that already has classes
# nothing is imported. Add --no-samples to keep a new database empty.
#
# The HorizontalPodAutoscaler (hpa.yaml) owns the replica count once it
# runs; re-applying this file sets it back to 3 until the HPA acts again
# (delete the replicas field if you re-apply often).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  replicas: 3
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: motioncost
      app.kubernetes.io/component: server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: motioncost
        app.kubernetes.io/component: server
    spec:
      # The server never talks to the Kubernetes API.
      automountServiceAccountToken: false
      enableServiceLinks: false
      # On SIGTERM the pod leaves the Services' endpoints (and the headless
      # name's records), health goes NOT_SERVING, calls get --grace-s (10 s)
      # to finish, and the process exits within grace + 1 s; this leaves
      # room. Work a killed pod held a lease on is taken over by
      # another pod within --lease-s.
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      # One pod a node where the cluster has the nodes, so that losing a
      # node loses one replica; preferred, so a small cluster still runs
      # them all.
      affinity:
        podAntiAffinity:
          preferredDuringSchedulingIgnoredDuringExecution:
            - weight: 100
              podAffinityTerm:
                topologyKey: kubernetes.io/hostname
                labelSelector:
                  matchLabels:
                    app.kubernetes.io/name: motioncost
                    app.kubernetes.io/component: server
      # And spread over zones, where the nodes have zones.
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: topology.kubernetes.io/zone
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: motioncost
              app.kubernetes.io/component: server
      containers:
        - name: motioncost
          image: motioncost:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - serve
            # The store is MOTIONCOST_STORE (below); /data is scratch only.
            - --data=/data
            - --listen=0.0.0.0:50051
            - --tokens=/run/secrets/motioncost/tokens
            - --metrics-listen=0.0.0.0:9090
            - --log-format=json
            - --grace-s=10
            - --work-threads=2
            - --cache-mb=256
            - --map-memory-mb=1024
            # PostgreSQL connections per pod (the default): pods times this
            # must stay under the server's max_connections (hpa.yaml).
            - --store-pool=8
            # A claim on a graph build or cost map lasts this long without
            # renewal (renewed every third of it while the work runs): work
            # of a pod that died is taken over by another after at most
            # this (the default).
            - --lease-s=10
            # With TLS (a Secret of the certificate and key mounted like the
            # tokens), the probes move to the plaintext health-only port,
            # since kubelet's gRPC probes speak no TLS:
            # - --tls-cert=/run/secrets/motioncost-tls/tls.crt
            # - --tls-key=/run/secrets/motioncost-tls/tls.key
            # - --health-listen=0.0.0.0:50052
          env:
            # The URL from the Secret, as the environment rather than an
            # argument, so its password is in neither the pod spec nor the
            # process's command line.
            - name: MOTIONCOST_STORE
              valueFrom:
                secretKeyRef:
                  name: motioncost-store
                  key: url
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          # Probes name a service: the overall "" entry is SERVING from the
          # start, while the named ones wait for the store (and, on an empty
          # database, the sample import).
          startupProbe:
            grpc:
              port: 50051
              service: motioncost.v1.QueryService
            # First start on an empty database: about a minute of sample
            # import; allow five.
            periodSeconds: 5
            failureThreshold: 60
            timeoutSeconds: 3
          readinessProbe:
            grpc:
              port: 50051
              service: motioncost.v1.QueryService
            periodSeconds: 5
            failureThreshold: 2
            timeoutSeconds: 3
          livenessProbe:
            grpc:
              port: 50051
              service: motioncost.v1.QueryService
            periodSeconds: 10
            failureThreshold: 3
            timeoutSeconds: 5
          # Memory: the map cache (--cache-mb) plus one map's budget
          # (--map-memory-mb) per work thread, plus graphs and headroom.
          # The CPU request is what the HPA's utilization is measured
          # against.
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 3Gi
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
            # A directory mount (not subPath), so an edited Secret reaches
            # the file and a SIGHUP reloads it. Every pod reads its own
            # copy: signal each one, or `kubectl rollout restart
            # deploy/motioncost` (no pod is down at any time).
            - name: tokens
              mountPath: /run/secrets/motioncost
              readOnly: true
      volumes:
        # Scratch, gone with the pod: nothing the service keeps lives here.
        - name: data
          emptyDir: {}
        - name: tokens
          secret:
            secretName: motioncost-tokens
            defaultMode: 0440
