# The motioncost server image. Build from the repository root:
#
#   docker build -f deploy/Dockerfile -t motioncost:0.1.0 .
#
# Two stages: a Rust toolchain builds the binary with plain
# `cargo build --release --locked` (the committed lock file), and a slim Debian
# runtime (the same release as the build image, so the same glibc) runs it
# as an unprivileged user.

FROM rust:1.95-bookworm AS build
SHELL ["/bin/bash", "-o", "pipefail", "-c"]
WORKDIR /build

# Dependencies first, in a layer of their own that only a change of the
# manifest, the lock file, build.rs or the proto invalidates: a source edit
# then rebuilds the crate alone. Cargo refuses a manifest whose declared
# benches have no file, so each `[[bench]]` gets an empty stand-in (cargo
# build never compiles benches; their real sources would only bust this
# layer). build.rs compiles the proto here already, with the protoc that
# protoc-bin-vendored ships.
COPY Cargo.toml Cargo.lock build.rs ./
COPY proto proto
RUN mkdir -p src benches \
    && echo 'fn main() {}' > src/main.rs \
    && touch src/lib.rs \
    && awk '/^\[\[bench\]\]/ { bench = 1; next } bench && /^name *=/ { gsub(/^name *= *"|".*$/, ""); print; bench = 0 }' Cargo.toml \
       | while read -r name; do echo 'fn main() {}' > "benches/$name.rs"; done \
    && cargo build --release --locked \
    && rm -rf src

# The real sources. COPY keeps their modification times, which can be older
# than the stand-ins' build, so touch the crate roots: cargo would otherwise
# call the stand-in binary fresh.
COPY src src
RUN touch src/lib.rs src/main.rs \
    && cargo build --release --locked

FROM debian:bookworm-slim

# ca-certificates: the system's root certificates, for TLS clients run in
# the container (`motioncost client` against an https:// server). Pinning
# its exact Debian version would break the build at each security update.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/*

# A fixed uid (10001, above any host's ordinary users) so Kubernetes'
# runAsUser and a host's `chown` can name it; /data is owned by it, and an
# empty named volume mounted there starts with that ownership.
RUN groupadd --system --gid 10001 motioncost \
    && useradd --system --uid 10001 --gid 10001 --no-create-home \
       --home-dir /nonexistent --shell /usr/sbin/nologin motioncost \
    && mkdir /data \
    && chown 10001:10001 /data

COPY --from=build /build/target/release/motioncost /usr/local/bin/motioncost
# The bundled CMU samples an empty store imports on its first start.
COPY samples /usr/share/motioncost/samples
ENV MOTIONCOST_SAMPLES=/usr/share/motioncost/samples

USER 10001:10001
VOLUME ["/data"]
# gRPC; plaintext health alone (with TLS on, for Kubernetes' probes);
# Prometheus /metrics.
EXPOSE 50051 50052 9090

# Docker's and Compose's health: the binary's own gRPC health client, which
# exits 1 unless every service is SERVING (health needs no token). An empty
# store imports the samples for about a minute before it serves, hence the
# start period. With TLS on the main port, point it at a plaintext
# --health-listen port instead. Kubernetes probes gRPC health natively
# (deploy/k8s/deployment.yaml).
HEALTHCHECK --interval=15s --timeout=5s --start-period=180s --retries=3 \
    CMD ["/usr/local/bin/motioncost", "client", "--server", "http://127.0.0.1:50051", "health"]
ENTRYPOINT ["/usr/local/bin/motioncost"]
# Off loopback the server requires a tokens file (see deploy/compose.yaml);
# this is where compose mounts its secret.
CMD ["serve", "--data", "/data", "--listen", "0.0.0.0:50051", \
     "--tokens", "/run/secrets/tokens", "--metrics-listen", "0.0.0.0:9090", \
     "--log-format", "json"]
