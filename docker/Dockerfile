# CPU image of the map-prediction service. Pure-Rust build (candle's default CPU backend, no
# MKL), so it needs nothing beyond the Rust toolchain and crates.io.
#   docker build -f docker/Dockerfile -t mapmae:0.1.0 .
#   docker run --rm -p 127.0.0.1:8080:8080 mapmae:0.1.0
#   curl --data-binary @map.png -H 'content-type: image/png' 'http://127.0.0.1:8080/v1/inpaint?fov_rings=2' -o out.png
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY benches benches
COPY clients clients
COPY weights weights
RUN cargo build --release --locked --bin mapmae-server

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* && useradd --system --uid 10001 mapmae
COPY --from=build /src/target/release/mapmae-server /usr/local/bin/mapmae-server
COPY --from=build /src/weights /opt/mapmae/weights
USER mapmae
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
