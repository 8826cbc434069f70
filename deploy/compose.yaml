# motioncost on one Docker host, in one of two shapes (Compose profiles;
# run one at a time, they publish the same host ports):
#
# - single: one server on the embedded redb store, on a named volume.
# - replicas: two servers over one PostgreSQL database, as in production
#   behind a load balancer; what one computes, the other serves.
#
# From the repository root:
#
#   mkdir -p deploy/secrets
#   motioncost token add --role admin --tokens deploy/secrets/tokens   # prints the token once
#   chmod 0644 deploy/secrets/tokens   # see "tokens" below
#   docker compose -f deploy/compose.yaml --profile single up -d --build
#
# or, for the replicas, make the PostgreSQL password once (hex, so that the
# URL needs no escaping; keep the file, since the database keeps the
# password it was created with):
#
#   echo "MOTIONCOST_PG_PASSWORD=$(openssl rand -hex 16)" > deploy/secrets/postgres.env
#   docker compose --env-file deploy/secrets/postgres.env -f deploy/compose.yaml --profile replicas up -d --build
#
# deploy/secrets/ is git-ignored. The password reaches the containers as
# environment variables (Compose fills it in from the env file), which
# `docker inspect` shows to whoever may run it. Without the env file it is
# empty, and postgres refuses to initialize its volume.
#
# The first start on an empty store imports the bundled samples (about a
# minute) before health reports SERVING. Both replicas do so on an empty
# database; uploads are idempotent (ids are content hashes) and graph
# builds are shared through leases, and a database that has classes gets
# no import.
name: motioncost

# What every motioncost service has in common.
x-motioncost: &motioncost
  build:
    context: ..
    dockerfile: deploy/Dockerfile
  image: motioncost:0.1.0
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

services:
  motioncost:
    <<: *motioncost
    profiles: [single]
    command:
      - serve
      - --data=/data
      - --listen=0.0.0.0:50051
      - --tokens=/run/secrets/tokens
      - --metrics-listen=0.0.0.0:9090
      - --log-format=json
      - --grace-s=10
      # TLS (then callers use https:// and bearer tokens never cross the
      # network in clear): add the secrets above and
      # - --tls-cert=/run/secrets/tls_cert
      # - --tls-key=/run/secrets/tls_key
      # - --tls-client-ca=/run/secrets/tls_client_ca   # mutual TLS
      # and, for the image's HEALTHCHECK (plaintext), a health-only port:
      # - --health-listen=127.0.0.1:50052
    # healthcheck:
    #   test: ["CMD", "/usr/local/bin/motioncost", "client", "--server",
    #          "http://127.0.0.1:50052", "health"]
    ports:
      # Loopback only until TLS is on; publish "50051:50051" then.
      - "127.0.0.1:50051:50051"
      # /metrics has no auth: keep it for the local Prometheus.
      - "127.0.0.1:9090:9090"
    volumes:
      - data:/data

  # The shared store of the replicas. Not published on the host: psql is
  # `docker compose -f deploy/compose.yaml exec postgres psql -U motioncost`.
  postgres:
    image: postgres:15
    profiles: [replicas]
    environment:
      POSTGRES_USER: motioncost
      POSTGRES_DB: motioncost
      POSTGRES_PASSWORD: ${MOTIONCOST_PG_PASSWORD:-}
    volumes:
      - pgdata:/var/lib/postgresql/data
    # Over TCP: while the image initializes a new volume, its temporary
    # server listens on the Unix socket only, so this is not ready early.
    healthcheck:
      test: ["CMD", "pg_isready", "-h", "127.0.0.1", "-U", "motioncost", "-d", "motioncost"]
      interval: 5s
      timeout: 3s
      retries: 12
      start_period: 30s
    restart: unless-stopped

  # Two replicas over the database, on host ports 50051 and 50061 (metrics
  # 9090 and 9091). The store is MOTIONCOST_STORE, the environment form of
  # --store, so the password is not on the process's command line (which
  # `ps` on the host shows). /data is scratch only: a tmpfs.
  motioncost-1:
    <<: *motioncost
    profiles: [replicas]
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      MOTIONCOST_STORE: postgres://motioncost:${MOTIONCOST_PG_PASSWORD:-}@postgres:5432/motioncost
    command: &replica-command
      - serve
      - --data=/data
      - --listen=0.0.0.0:50051
      - --tokens=/run/secrets/tokens
      - --metrics-listen=0.0.0.0:9090
      - --log-format=json
      - --grace-s=10
      # The defaults, named: PostgreSQL connections per replica, and how
      # long a claim on a build or map lasts unrenewed (work of a replica
      # that died is taken over by the other after at most this).
      - --store-pool=8
      - --lease-s=10
    ports:
      - "127.0.0.1:50051:50051"
      - "127.0.0.1:9090:9090"
    tmpfs:
      - /data

  motioncost-2:
    <<: *motioncost
    profiles: [replicas]
    depends_on:
      postgres:
        condition: service_healthy
    environment:
      MOTIONCOST_STORE: postgres://motioncost:${MOTIONCOST_PG_PASSWORD:-}@postgres:5432/motioncost
    command: *replica-command
    ports:
      - "127.0.0.1:50061:50051"
      - "127.0.0.1:9091:9090"
    tmpfs:
      - /data

secrets:
  # Compose bind-mounts a file secret with the host file's owner and mode,
  # so the container's user (uid 10001) must be able to read it: the file
  # holds only SHA-256 hashes of the tokens, so 0644 exposes no token (or
  # `chown 10001` it and keep 0600). `motioncost token add` appends in
  # place, so the running servers see new tokens after
  # `docker compose -f deploy/compose.yaml kill -s HUP motioncost` (or
  # `... kill -s HUP motioncost-1 motioncost-2`).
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
  # The PostgreSQL cluster, which keeps the password it was created with.
  pgdata:
