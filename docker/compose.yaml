# Three replicas of the server behind HAProxy, on one host. From the repository root:
#   docker compose -f docker/compose.yaml up --build
#   podman-compose -f docker/compose.yaml up -d --build   (podman-compose 1.6; see README.md)
#   curl -s http://127.0.0.1:8080/info
# Only the load balancer is published, and only on the host's loopback; the replicas are
# reachable inside the compose network alone, which is why they may listen on 0.0.0.0 there.
name: mapmae

services:
  mapmae:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: mapmae:0.1.0
    deploy:
      # `mode: replicated` is the default of the compose spec; podman-compose reads `replicas`
      # only when it is written out.
      mode: replicated
      replicas: 3
      resources:
        limits:
          cpus: "2"
          # Peak resident memory measured under the default admission limits (1000 closed-loop
          # uncertainty agents) was 1.19 GiB; closed-loop inpainting load stays near 270 MiB.
          memory: 1536M
    environment:
      MAPMAE_HOST: 0.0.0.0
      MAPMAE_PORT: "8080"
      MAPMAE_MODEL: /opt/mapmae/weights/mapmae-small
      MAPMAE_JSON_LOGS: "true"
    # Liveness: the process answers at all. Readiness (/health) is what HAProxy checks below,
    # so a replica that is warming up or draining gets no new requests.
    healthcheck:
      test: ["CMD", "curl", "-sf", "http://127.0.0.1:8080/live"]
      interval: 10s
      timeout: 3s
      retries: 3
      start_period: 60s
    restart: unless-stopped
    # SIGTERM drains: the longest an admitted request can still take (header read 10 s, body
    # read 30 s, request deadline 30 s by default) plus a margin, as in the Kubernetes manifest.
    stop_signal: SIGTERM
    stop_grace_period: 80s
    read_only: true
    tmpfs:
      - /tmp:size=64m
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    expose: ["8080"]

  lb:
    # Debian's HAProxy package in a local image (haproxy.Dockerfile): no registry needed.
    build:
      context: .
      dockerfile: haproxy.Dockerfile
    image: mapmae-haproxy:2.6
    # Started with the replicas, not after them: HAProxy's own /health checks admit each replica
    # when it is ready (and init-addr none lets it start before their names resolve), whereas a
    # wait for `service_healthy` needs health checks that podman runs only under systemd.
    depends_on:
      mapmae:
        condition: service_started
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    environment:
      # The stats page (/stats, /stats;csv) on the container's interfaces, published below on
      # the host's loopback only: which replicas are in the pool, and since when.
      MAPMAE_LB_STATS_BIND: ":8404"
    ports:
      - "127.0.0.1:${MAPMAE_LB_PORT:-8080}:8080"
      - "127.0.0.1:${MAPMAE_LB_STATS_PORT:-8404}:8404"
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
