# CPU image of the map-prediction service. Pure-Rust build (candle's default CPU backend, no
# MKL), so it needs nothing beyond the Rust toolchain and crates.io. From the repository root:
#   docker build -f docker/Dockerfile -t mapmae:0.1.0 .
#   podman build --format docker -f docker/Dockerfile -t mapmae:0.1.0 .  # docker format keeps HEALTHCHECK
#   docker run --rm --read-only -p 127.0.0.1:8080:8080 mapmae:0.1.0
#   curl --data-binary @tests/fixtures/maps/smoke_map.png -H 'content-type: image/png' 'http://127.0.0.1:8080/v1/inpaint?fov_rings=2' -o out.png
# docker/test.sh builds and tests it with podman on a machine without a registry (README there).
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY benches benches
COPY clients clients
COPY weights weights
# Cache mounts keep the crates and the compiled dependencies between builds (BuildKit, buildah),
# so a change to the service recompiles the service only; the binary leaves the cache by `install`.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin mapmae-server \
    && install -m 0755 target/release/mapmae-server /usr/local/bin/mapmae-server

FROM debian:bookworm-slim
# curl: the HEALTHCHECK's probe. The service itself needs no package.
RUN apt-get update && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* && useradd --system --uid 10001 mapmae
COPY --from=build /usr/local/bin/mapmae-server /usr/local/bin/mapmae-server
# The default model only: the untrained placeholder is for checkouts that lack it.
COPY --from=build /src/weights/mapmae-small /opt/mapmae/weights/mapmae-small
USER 10001
# Inside a container the service must listen on all interfaces; the host decides exposure.
ENV MAPMAE_HOST=0.0.0.0 \
    MAPMAE_PORT=8080 \
    MAPMAE_MODEL=/opt/mapmae/weights/mapmae-small \
    MAPMAE_JSON_LOGS=true
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s \
    CMD curl -sf http://127.0.0.1:8080/health || exit 1
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/mapmae-server"]
