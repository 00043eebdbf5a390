#!/usr/bin/env bash
# Closed-loop load benchmark of the server on the default model, loopback only, bounded.
#   bench/load.sh [SECONDS] [MAX_BATCH]   -> a Markdown table per run on stdout, JSON in $OUT
# Prints req/s and p50/p95/p99 per endpoint at 1, 8, 64 (and 1000) agents.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS="${1:-10}"
BATCH="${2:-16}"
OUT="${OUT:-/tmp/mapmae-load}"
PORT="${PORT:-18555}"
mkdir -p "$OUT"
cargo build --release -q --bin mapmae-server -p mapmae-clients --bin mapmae-load 2>/dev/null || cargo build --release -q --bin mapmae-server && cargo build --release -q -p mapmae-clients --bin mapmae-load
target/release/mapmae-server --port "$PORT" --max-batch "$BATCH" --max-concurrent 2048 --queue-depth 2048 >"$OUT/server.log" 2>&1 &
PID=$!
trap 'kill $PID 2>/dev/null || true' EXIT
for _ in $(seq 1 120); do curl -sf "http://127.0.0.1:$PORT/health" >/dev/null && break; sleep 0.5; done
for ep in inpaint-png inpaint uncertainty; do
  for agents in 1 8 64 ${AGENTS_EXTRA:-}; do
    echo "### $ep, $agents agents, max_batch $BATCH"
    target/release/mapmae-load --server "http://127.0.0.1:$PORT" --agents "$agents" --duration "${SECS}s" \
      --endpoint "$ep" --scenario fov --fov-rings 2 --quiet --json "$OUT/$ep-$agents-b$BATCH.json" | sed -n '1,40p'
  done
done
