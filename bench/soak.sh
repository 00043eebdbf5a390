#!/usr/bin/env bash
# Soak: closed-loop agents against the release server on loopback for a long, bounded run,
# sampling the server's resident memory (VmRSS) as it goes.
#   bench/soak.sh [DURATION] [AGENTS]   (defaults: 10m, 1000)
# Passes (exit 0) when the server's RSS at the end is at most MAX_GROWTH % (default 5) above its
# level after the warm-up, and no answer was a 5xx, lost or mismatched. Markdown on stdout, the
# full report with every RSS sample in $OUT/soak.json, the server's log in $OUT/server.log.
# WARM_UP (default 180s) and RSS_WINDOW (default 60s) set the windows whose medians are compared:
# on 2 cores, 1000 agents take about 3 minutes to settle into their 429-and-retry steady state,
# and the server's RSS ramps until they have.
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION="${1:-10m}"
AGENTS="${2:-1000}"
OUT="${OUT:-/tmp/mapmae-soak}"
PORT="${PORT:-18556}"
mkdir -p "$OUT"
cargo build --release -q --bin mapmae-server
cargo build --release -q -p mapmae-clients --bin mapmae-load
target/release/mapmae-server --port "$PORT" >"$OUT/server.log" 2>&1 &
PID=$!
trap 'kill $PID 2>/dev/null || true' EXIT
for _ in $(seq 1 120); do curl -sf "http://127.0.0.1:$PORT/health" >/dev/null && break; sleep 0.5; done
target/release/mapmae-load --server "http://127.0.0.1:$PORT" --agents "$AGENTS" --duration "$DURATION" \
  --endpoint mixed --soak-pid "$PID" --warm-up "${WARM_UP:-180s}" --rss-window "${RSS_WINDOW:-60s}" \
  --max-rss-growth "${MAX_GROWTH:-5}" --quiet --json "$OUT/soak.json"
