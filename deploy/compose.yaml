# motioncost on one Docker host. From the repository root:
#
#   mkdir -p deploy/secrets
#   motioncost token add --role admin --tokens deploy/secrets/tokens   # prints the token once
#   chmod 0644 deploy/secrets/tokens   # see "tokens" below
#   docker compose -f deploy/compose.yaml up -d --build
#
# deploy/secrets/ is git-ignored. The first start on an empty volume imports
# the bundled samples (about a minute) before health reports SERVING.
name: motioncost

services:
  motioncost:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: motioncost:0.1.0
    command:
      - serve
      - --data=/data
      - --listen=0.0.0.0:50051
      - --tokens=/run/secrets/tokens
      - --metrics-listen=0.0.0.0:9090
      - --log-format=json
      - --grace-s=10
      # TLS (then callers use https:// and bearer tokens never cross the
      # network in clear): add the secrets below and
      # - --tls-cert=/run/secrets/tls_cert
      # - --tls-key=/run/secrets/tls_key
      # - --tls-client-ca=/run/secrets/tls_client_ca   # mutual TLS
    ports:
      # Loopback only until TLS is on; publish "50051:50051" then.
      - "127.0.0.1:50051:50051"
      # /metrics has no auth: keep it for the local Prometheus.
      - "127.0.0.1:9090:9090"
    volumes:
      - data:/data
    secrets:
      - tokens
      # - tls_cert
      # - tls_key
      # - tls_client_ca
    # SIGTERM starts the graceful shutdown, which ends within --grace-s
    # plus a second; Docker sends SIGKILL after this period.
    stop_signal: SIGTERM
    stop_grace_period: 15s
    restart: unless-stopped
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]

secrets:
  # Compose bind-mounts a file secret with the host file's owner and mode,
  # so the container's user (uid 10001) must be able to read it: the file
  # holds only SHA-256 hashes of the tokens, so 0644 exposes no token (or
  # `chown 10001` it and keep 0600). `motioncost token add` appends in
  # place, so the running server sees new tokens after
  # `docker compose -f deploy/compose.yaml kill -s HUP motioncost`.
  tokens:
    file: ./secrets/tokens
  # tls_cert:
  #   file: ./secrets/server.pem
  # tls_key:
  #   file: ./secrets/server.key
  # tls_client_ca:
  #   file: ./secrets/client-ca.pem

volumes:
  # A new named volume takes the image's /data, owned by uid 10001.
  data:
