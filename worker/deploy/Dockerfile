# A minimal worker image. Build from the repository root:
#   docker build -f worker/deploy/Dockerfile -t entropy-tree-worker .
# (Not built or run in CI: this machine has no Docker engine.)
FROM rust:1.95-slim AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p worker --bin worker

FROM debian:bookworm-slim
COPY --from=build /src/target/release/worker /usr/local/bin/worker
USER 65534
ENV XDG_CACHE_HOME=/tmp/cache
ENTRYPOINT ["/usr/local/bin/worker"]
