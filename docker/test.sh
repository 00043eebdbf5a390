#!/usr/bin/env bash
# Builds the image from docker/Dockerfile with podman and tests it, then runs docker/compose.yaml
# (3 replicas behind HAProxy) under load while replicas are killed and restarted. From no local
# image to a verdict; what it measures is printed at the end and recorded in docker/README.md.
#   docker/test.sh            # as root, on Debian bookworm; installs what it needs with apt-get
# Not run by CI (it needs root, podman and about half an hour). Loopback only: the container and
# the balancer are published on 127.0.0.1, and every request goes there.
#
# Environment: PORT (the single container, 18480), LB_PORT / LB_STATS_PORT (the balancer, 18481 /
# 18482), STATE (base image tarballs, the podman-compose venv and the logs; ~/.cache/mapmae/
# docker-test), LOAD_BIN (mapmae-load; target/release/mapmae-load, built when missing).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PORT="${PORT:-18480}"
LB_PORT="${LB_PORT:-18481}"
LB_STATS_PORT="${LB_STATS_PORT:-18482}"
STATE="${STATE:-$HOME/.cache/mapmae/docker-test}"
LOAD_BIN="${LOAD_BIN:-target/release/mapmae-load}"
IMAGE=mapmae:0.1.0
COMPOSE_VERSION=1.6.0
VENV="$HOME/.cache/mapmae/podman-compose-$COMPOSE_VERSION"
SUITE="bookworm"
MIRROR="http://deb.debian.org/debian"
SOURCES=("deb $MIRROR $SUITE main" "deb $MIRROR $SUITE-updates main"
  "deb http://deb.debian.org/debian-security $SUITE-security main")
export CONTAINERS_CONF="$ROOT/docker/podman/containers.conf"
mkdir -p "$STATE"
REPORT="$STATE/report.txt"
: >"$REPORT"

log() { printf '[%s] %s\n' "$(date +%T)" "$*" >&2; }
fail() { log "FAIL: $*"; exit 1; }
record() { printf '%s\n' "$*" | tee -a "$REPORT" >&2; }
now_ms() { date +%s%3N; }
cleanup() {
  podman rm -f -t 0 mapmae-test >/dev/null 2>&1 || true
  if [ -x "$VENV/bin/podman-compose" ]; then
    compose down -t 5 >/dev/null 2>&1 || true
  fi
}
trap cleanup EXIT

# --- Tools --------------------------------------------------------------------------------
missing=()
for pair in podman:podman buildah:buildah runc:runc mmdebstrap:mmdebstrap curl:curl jq:jq \
  netavark:netavark aardvark-dns:aardvark-dns; do
  cmd=${pair%%:*} pkg=${pair#*:}
  command -v "$cmd" >/dev/null || [ -x "/usr/lib/podman/$cmd" ] || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  log "installing ${missing[*]}"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" uidmap
fi
record "podman $(podman version --format '{{.Client.Version}}'), buildah $(buildah version | awk '/^Version/ {print $2}'), $(runc --version | head -1)"
record "CPU: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores; load average at start $(cut -d' ' -f1-3 /proc/loadavg)"

# --- Base images ----------------------------------------------------------------------------
# The Dockerfile's FROM lines name upstream images; without a registry, images of the same names
# are made from Debian's packages. The Rust one is Debian's rustc-web / cargo-web (1.96, from
# bookworm-security) instead of rustup's toolchain: the build needs only cargo and a C linker.
base_image() { # name, packages (comma list), extra podman-import --change options...
  local name=$1 packages=$2
  shift 2
  podman image exists "$name" && return
  log "making $name from Debian packages ($packages)"
  local t0 tar="$STATE/$(echo "$name" | tr '/:' '__').tar"
  t0=$(now_ms)
  nice -n 5 mmdebstrap --quiet --variant=minbase --include="$packages" "$SUITE" "$tar" "${SOURCES[@]}"
  podman import --change 'CMD ["bash"]' "$@" "$tar" "$name" >/dev/null
  rm -f "$tar"
  record "base image $name: made in $(( ($(now_ms) - t0) / 1000 )) s"
}
FROM_BUILD=$(awk '/^FROM .* AS build/ {print $2}' docker/Dockerfile)
FROM_RUN=$(awk '/^FROM / && !/ AS / {print $2}' docker/Dockerfile)
base_image "docker.io/library/$FROM_RUN" ca-certificates
base_image "docker.io/library/$FROM_BUILD" ca-certificates,rustc-web,cargo-web,gcc,libc6-dev,curl \
  --change 'ENV CARGO_HOME=/usr/local/cargo'

# --- The image ------------------------------------------------------------------------------
# The build fetches crates from crates.io. Where TLS to it is intercepted by a proxy whose CA the
# host trusts (as on the test machine), the host's CA bundle is lent to the build's RUN steps;
# it is not copied into any layer.
build_opts=(--format docker --pull=never --layers)
if [ -r /etc/ssl/certs/ca-certificates.crt ]; then
  build_opts+=(--volume /etc/ssl/certs/ca-certificates.crt:/etc/ssl/certs/ca-certificates.crt:ro)
fi
log "building $IMAGE (a cold build compiles the workspace's dependencies: tens of minutes here)"
t0=$(now_ms)
nice -n 5 podman build "${build_opts[@]}" -f docker/Dockerfile -t "$IMAGE" . >"$STATE/build.log" 2>&1 ||
  { tail -30 "$STATE/build.log"; fail "image build"; }
record "image build: $(( ($(now_ms) - t0) / 1000 )) s (niced; see $STATE/build.log)"
size=$(podman image inspect "$IMAGE" --format '{{.Size}}')
base_size=$(podman image inspect "docker.io/library/$FROM_RUN" --format '{{.Size}}')
record "image size: $((size / 1000000)) MB, of which the $FROM_RUN stand-in is $((base_size / 1000000)) MB"
[ "$(podman image inspect "$IMAGE" --format '{{.Config.User}}')" = 10001 ] || fail "image user is not 10001"
podman image inspect "$IMAGE" --format '{{json .Config.Healthcheck}}' | grep -q '/health' ||
  fail "the image has no HEALTHCHECK (was it built with --format docker?)"

# --- One container: smoke, non-root, read-only, health check, drain ---------------------------
run_opts=(--read-only --tmpfs /tmp:size=64m --cap-drop ALL --security-opt no-new-privileges
  -p "127.0.0.1:$PORT:8080")
BASE="http://127.0.0.1:$PORT"
wait_ready() { # base URL, seconds; prints the milliseconds it took
  local t0 deadline
  t0=$(now_ms) deadline=$(($(now_ms) + $2 * 1000))
  until curl -sf -o /dev/null "$1/health"; do
    [ "$(now_ms)" -lt "$deadline" ] || return 1
    sleep 0.05
  done
  echo $(($(now_ms) - t0))
}
t0=$(now_ms)
podman run -d --name mapmae-test "${run_opts[@]}" "$IMAGE" >/dev/null
ready=$(wait_ready "$BASE" 120) || { podman logs mapmae-test | tail; fail "not ready in 120 s"; }
record "start-up to ready (podman run to the first 200 from /health): $(($(now_ms) - t0)) ms"
SMOKE_BASE="$BASE" tests/smoke.sh >"$STATE/smoke.log" 2>&1 || { tail "$STATE/smoke.log"; fail "smoke test"; }
record "smoke test in the container: $(tail -1 "$STATE/smoke.log")"
[ "$(podman exec mapmae-test id -u)" = 10001 ] || fail "the server runs as $(podman exec mapmae-test id -u)"
if podman exec mapmae-test sh -c 'echo x > /opt/mapmae/x' 2>/dev/null; then fail "the root filesystem is writable"; fi
podman exec mapmae-test test -s /opt/mapmae/weights/mapmae-small/model.safetensors || fail "no default model in the image"
info=$(curl -sf "$BASE/info")
[ "$(jq -r .model.id <<<"$info")" = mapmae-small ] || fail "/info serves $(jq -r .model.id <<<"$info")"
if grep -q '/opt/\|/src/' <<<"$info"; then fail "/info names a path: $info"; fi
podman healthcheck run mapmae-test >/dev/null || fail "HEALTHCHECK failed"
[ "$(podman inspect mapmae-test --format '{{.State.Health.Status}}')" = healthy ] || fail "not healthy"
record "container: uid 10001, read-only root filesystem, default model $(jq -r '.model.id + " (" + .model.licence + ", sha256 " + .model.sha256[0:12] + ")"' <<<"$info"), HEALTHCHECK healthy"

# SIGTERM with requests in flight: 8 uncertainty requests of 32 samples each (seconds of work
# on 2 cores), the signal while they run; every one must come back complete, the container
# must exit 0, and a request sent after the signal must not be served.
drain_dir="$STATE/drain"
rm -rf "$drain_dir" && mkdir -p "$drain_dir"
for i in $(seq 1 8); do
  (curl -s -o "$drain_dir/$i.png" -w '%{http_code}' --data-binary @tests/fixtures/maps/smoke_map.png \
    -H 'content-type: image/png' "$BASE/v1/uncertainty?fov_rings=3&n=32&seed=$i" >"$drain_dir/$i.code"
  now_ms >"$drain_dir/$i.end") &
done
sleep 0.5
t_term=$(now_ms)
podman stop -t 80 mapmae-test >/dev/null &
stop_pid=$!
sleep 0.3
after=$(curl -s -o /dev/null -w '%{http_code}' --max-time 5 "$BASE/health" || true)
wait "$stop_pid"
wait
t_done=$(now_ms)
for i in $(seq 1 8); do
  [ "$(cat "$drain_dir/$i.code")" = 200 ] || fail "request $i in flight at SIGTERM got $(cat "$drain_dir/$i.code")"
  head -c 8 "$drain_dir/$i.png" | od -An -tx1 | grep -q "89 50 4e 47" || fail "request $i: not a PNG"
done
[ "$after" != 200 ] || fail "a request after SIGTERM was answered 200"
in_flight=$(cat "$drain_dir"/*.end | awk -v t="$t_term" '$1 > t' | wc -l)
[ "$in_flight" -gt 0 ] || fail "every request was done before SIGTERM: nothing drained"
code=$(podman inspect mapmae-test --format '{{.State.ExitCode}}')
[ "$code" = 0 ] || fail "exit code $code after SIGTERM"
record "SIGTERM drain: 8 of 8 uncertainty requests answered 200 ($in_flight of them still running at the signal), /health after the signal: ${after:-000}, exit 0, $((t_done - t_term)) ms from SIGTERM to exit"
podman rm -f mapmae-test >/dev/null

# --- Compose: 3 replicas behind HAProxy ---------------------------------------------------------
if [ ! -x "$VENV/bin/podman-compose" ]; then
  log "installing podman-compose $COMPOSE_VERSION into $VENV"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q "podman-compose==$COMPOSE_VERSION"
fi
export MAPMAE_LB_PORT="$LB_PORT" MAPMAE_LB_STATS_PORT="$LB_STATS_PORT"
compose() { "$VENV/bin/podman-compose" -f "$ROOT/docker/compose.yaml" "$@"; }
[ -x "$LOAD_BIN" ] || nice -n 5 cargo build --release -p mapmae-clients --bin mapmae-load
STATS="http://127.0.0.1:$LB_STATS_PORT/stats;csv"

# Each server slot's status and address from HAProxy's stats, "status addr" per line (the
# status may be two words, "UP 1/2"; the address is last).
lb_servers() {
  curl -sf --max-time 2 "$STATS" | awk -F, '
    NR == 1 { for (i = 1; i <= NF; i++) { k = $i; sub(/^# /, "", k); col[k] = i } }
    $1 == "mapmae" && $2 != "BACKEND" { a = $col["addr"]; sub(/:.*/, "", a); print $col["status"], a }'
}
lb_up_count() { lb_servers | awk '$1 == "UP" && $2 != ""' | wc -l; }
ip_of() { podman inspect "$1" --format '{{range .NetworkSettings.Networks}}{{.IPAddress}}{{end}}'; }
wait_up() { # count, seconds
  local deadline=$(($(now_ms) + $2 * 1000))
  until [ "$(lb_up_count)" -ge "$1" ]; do
    [ "$(now_ms)" -lt "$deadline" ] || { lb_servers; return 1; }
    sleep 0.1
  done
}

log "compose: building the balancer image and starting 3 replicas"
compose build lb >"$STATE/compose-build.log" 2>&1 || { tail "$STATE/compose-build.log"; fail "compose build"; }
t0=$(now_ms)
compose up -d >"$STATE/compose-up.log" 2>&1 || { tail "$STATE/compose-up.log"; fail "compose up"; }
mapfile -t replicas < <(podman ps --filter label=com.docker.compose.service=mapmae --format '{{.Names}}' | sort)
[ ${#replicas[@]} -eq 3 ] || fail "compose started ${#replicas[@]} replicas: ${replicas[*]}"
wait_up 3 120 || fail "the balancer does not see 3 replicas up"
record "compose: 3 replicas (${replicas[*]}) up behind HAProxy $(( ($(now_ms) - t0) / 1000 )) s after 'up'"
for r in "${replicas[@]}"; do
  podman healthcheck run "$r" >/dev/null || fail "$r: container health check"
done
SMOKE_BASE="http://127.0.0.1:$LB_PORT" tests/smoke.sh >"$STATE/smoke-lb.log" 2>&1 ||
  { tail "$STATE/smoke-lb.log"; fail "smoke test through the balancer"; }
record "smoke test through the balancer: $(tail -1 "$STATE/smoke-lb.log")"

# Load through the balancer while replica 2, then replica 3, is killed (SIGKILL) and started
# again. The load generator retries what a dying replica causes (--retry-failover) and checks
# every answer against its own request.
load() { # name, seconds
  "$LOAD_BIN" --server "http://127.0.0.1:$LB_PORT" --agents 16 --duration "$2s" --endpoint mixed \
    --scenario fov --retry-failover --max-attempts 8 --quiet --json "$STATE/load-$1.json" \
    >"$STATE/load-$1.md" 2>"$STATE/load-$1.err"
}
# Milliseconds until the slot with address $1 is not UP any more (down, or gone from DNS).
time_out_of_pool() {
  local t0 deadline
  t0=$1 deadline=$(($(now_ms) + 30000))
  while lb_servers | awk -v ip="$2" '$NF == ip && $1 == "UP" {found = 1} END {exit !found}'; do
    [ "$(now_ms)" -lt "$deadline" ] || return 1
    sleep 0.05
  done
  echo $(($(now_ms) - t0))
}
load kill 60 &
load_pid=$!
sleep 10
for victim in "${replicas[1]}" "${replicas[2]}"; do
  ip=$(ip_of "$victim")
  t_kill=$(now_ms)
  podman kill -s KILL "$victim" >/dev/null
  out=$(time_out_of_pool "$t_kill" "$ip") || fail "$victim stayed in the pool 30 s after SIGKILL"
  sleep 3
  t_start=$(now_ms)
  podman start "$victim" >/dev/null
  wait_up 3 120 || fail "$victim did not rejoin"
  record "SIGKILL $victim ($ip): out of the pool after $out ms; started again, back in $(($(now_ms) - t_start)) ms"
  sleep 8
done
wait "$load_pid" || true

# Rolling restart: each replica in turn stopped (SIGTERM: drain), started and back in the pool
# before the next; the load generator again retries, and counts what it had to send again.
load roll 75 &
load_pid=$!
sleep 8
t_roll=$(now_ms)
for r in "${replicas[@]}"; do
  podman stop -t 80 "$r" >/dev/null
  podman start "$r" >/dev/null
  wait_up 3 120 || fail "$r did not rejoin"
  sleep 3
done
record "rolling restart of 3 replicas: $(( ($(now_ms) - t_roll) / 1000 )) s"
wait "$load_pid" || true

verdict=0
for run in kill roll; do
  j="$STATE/load-$run.json"
  [ -s "$j" ] || { tail "$STATE/load-$run.err"; fail "load run $run wrote no report"; }
  record "load ($run): $(jq -r '.tally | "issued \(.issued), ok \(.ok), lost \(.lost), mismatched \(.mismatched), mixed up \(.mixed_up), sent again after a failover \(.failover_retries), 429s \(.rejections_429), errors by status \(.errors_by_status)"' "$j"); $(jq -r '"\(.throughput_rps * 10 | round / 10) answers/s over \(.wall_s | round) s; passed: \(.passed)"' "$j")"
  jq -e '.passed and .tally.lost == 0 and .tally.mismatched == 0 and .tally.mixed_up == 0' "$j" >/dev/null || verdict=1
done
[ "$verdict" = 0 ] || fail "a load run lost, mismatched or failed answers (see $STATE/load-*.md)"
log "PASS; figures in $REPORT"
cat "$REPORT"
