# One replica: redb is a single-writer store in one file on the volume, so
# two pods must never hold it at once (strategy Recreate: the old pod stops
# before the new one starts).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: motioncost
  labels:
    app.kubernetes.io/name: motioncost
    app.kubernetes.io/component: server
spec:
  replicas: 1
  strategy:
    type: Recreate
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
      # SIGTERM: health goes NOT_SERVING, calls get --grace-s (10 s) to
      # finish, and the process exits within grace + 1 s; this leaves room.
      terminationGracePeriodSeconds: 20
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # Makes the volume writable by the server's group.
        fsGroup: 10001
        fsGroupChangePolicy: OnRootMismatch
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: motioncost
          image: motioncost:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - serve
            - --data=/data
            - --listen=0.0.0.0:50051
            - --tokens=/run/secrets/motioncost/tokens
            - --metrics-listen=0.0.0.0:9090
            - --log-format=json
            - --grace-s=10
            - --work-threads=2
            - --cache-mb=256
            - --map-memory-mb=1024
            # With TLS (a Secret of the certificate and key mounted like the
            # tokens), the probes move to the plaintext health-only port,
            # since kubelet's gRPC probes speak no TLS:
            # - --tls-cert=/run/secrets/motioncost-tls/tls.crt
            # - --tls-key=/run/secrets/motioncost-tls/tls.key
            # - --health-listen=0.0.0.0:50052
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          # Probes name a service: the overall "" entry is SERVING from the
          # start, while the named ones wait for the store (and, on a first
          # start, the sample import).
          startupProbe:
            grpc:
              port: 50051
              service: motioncost.v1.QueryService
            # First start on an empty volume: about a minute of sample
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
          # The server writes nothing but /data, so the read-only root
          # needs no writable /tmp.
          volumeMounts:
            - name: data
              mountPath: /data
            # A directory mount (not subPath), so an edited Secret reaches
            # the file and a SIGHUP reloads it.
            - name: tokens
              mountPath: /run/secrets/motioncost
              readOnly: true
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: motioncost-data
        - name: tokens
          secret:
            secretName: motioncost-tokens
            defaultMode: 0440
