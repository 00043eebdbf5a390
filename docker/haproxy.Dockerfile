# The load balancer of docker/compose.yaml: Debian's HAProxy (2.6 in bookworm), so the image
# builds from Debian's archive alone, where no container registry is reachable; docker/haproxy.cfg
# keeps to what 2.6 and later read alike. compose.yaml builds it; by hand, from docker/:
#   docker build -f haproxy.Dockerfile -t mapmae-haproxy:2.6 .
FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends haproxy \
    && rm -rf /var/lib/apt/lists/*
USER haproxy
STOPSIGNAL SIGUSR1
# -db: stay in the foreground, log to stdout (the config's `log stdout`).
ENTRYPOINT ["/usr/sbin/haproxy", "-db", "-f", "/usr/local/etc/haproxy/haproxy.cfg"]
