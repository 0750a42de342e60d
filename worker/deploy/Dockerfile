# The worker image. Build from the repository root:
#   docker build -f worker/deploy/Dockerfile -t entropy-tree-worker:0.1 .
#   podman build -f worker/deploy/Dockerfile -t entropy-tree-worker:0.1 .
# Both stages are Debian 12 (bookworm), so the binary's glibc matches the
# runtime's. Without a registry, worker/deploy/container/assemble.sh builds
# an equivalent image from a locally built binary (FROM scratch).
FROM docker.io/library/rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
# stripped: ~7 MB instead of ~72 MB with symbols
RUN cargo build --release --locked -p worker --bin worker && strip target/release/worker

FROM docker.io/library/debian:bookworm-slim
COPY --from=build /src/target/release/worker /usr/local/bin/worker
# no root inside the container; the scene cache lives in a writable tmp dir
USER 65534:65534
ENV XDG_CACHE_HOME=/tmp/cache NO_COLOR=1
# No HEALTHCHECK: a worker opens no port. It exits 0 when its job is done,
# non-zero on errors (3 = coordinator unreachable), and hands its leases
# back on SIGTERM; Kubernetes' restartPolicy and Job status are its
# liveness story (see k8s-job.yaml).
ENTRYPOINT ["/usr/local/bin/worker"]
