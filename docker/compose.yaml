# Three replicas of the server behind HAProxy, on one host. From the repository root:
#   docker compose -f docker/compose.yaml up --build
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
    image: haproxy:3.2
    depends_on:
      mapmae:
        condition: service_healthy
    volumes:
      - ./haproxy.cfg:/usr/local/etc/haproxy/haproxy.cfg:ro
    ports:
      - "127.0.0.1:8080:8080"
    read_only: true
    cap_drop: [ALL]
    security_opt: ["no-new-privileges:true"]
    restart: unless-stopped
