#!/usr/bin/env bash
# Overload with mixed requests: the share of attempts refused with 429, per endpoint, under the
# server's default admission limits. Admission counts requests, so an uncertainty request (its
# samples split into one job per worker) should be refused about as often as an inpainting.
#   bench/admission_share.sh [SERVER_BIN ...]   (default: target/release/mapmae-server)
# Each binary in turn, ROUNDS times (default 2), alternated; one line per run on stdout.
# AGENTS (200) and DURATION (30s) set the load: mapmae-load --endpoint mixed --scenario fov.
set -euo pipefail
cd "$(dirname "$0")/.."
PORT="${PORT:-18557}"
AGENTS="${AGENTS:-200}"
DURATION="${DURATION:-30s}"
ROUNDS="${ROUNDS:-2}"
OUT="${OUT:-/tmp/mapmae-admission}"
LOAD="${LOAD_BIN:-target/release/mapmae-load}"
[ $# -gt 0 ] || set -- target/release/mapmae-server
mkdir -p "$OUT"
for round in $(seq 1 "$ROUNDS"); do
  for bin in "$@"; do
    "$bin" --port "$PORT" >"$OUT/server.log" 2>&1 &
    pid=$!
    for _ in $(seq 1 240); do curl -sf "http://127.0.0.1:$PORT/health" >/dev/null && break; sleep 0.25; done
    json="$OUT/run-$round-$(basename "$bin").json"
    "$LOAD" --server "http://127.0.0.1:$PORT" --agents "$AGENTS" --duration "$DURATION" \
      --endpoint mixed --scenario fov --quiet --json "$json" >/dev/null || true
    kill "$pid"; wait "$pid" || true
    jq -r --arg bin "$bin" --arg round "$round" '
      [.endpoints[] | "\(.endpoint): \(.rejections_429) of \(.rejections_429 + .ok) attempts 429 (\(if .rejections_429 + .ok > 0 then (1000 * .rejections_429 / (.rejections_429 + .ok) | round / 10) else 0 end) %), \(.ok) answered"]
      | "round \($round) \($bin): " + join("; ") ' "$json"
  done
done
