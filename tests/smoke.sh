#!/usr/bin/env bash
# Curl smoke test: starts the server (the release binary, embedded default model unless
# MAPMAE_MODEL is set), exercises every endpoint, checks status codes and output sizes, stops it.
#   tests/smoke.sh                      # builds with cargo if needed
#   MAPMAE_MODEL=nearest tests/smoke.sh # against a baseline
#   SMOKE_BASE=http://127.0.0.1:18080 tests/smoke.sh  # a server already running (a container):
#                                       # started and stopped by whoever started it
# Loopback only; exits non-zero on the first failed check.
set -euo pipefail
cd "$(dirname "$0")/.."
PORT="${SMOKE_PORT:-18080}"
BASE="${SMOKE_BASE:-http://127.0.0.1:${PORT}}"
WORK="$(mktemp -d)"
trap '[ -n "${PID:-}" ] && kill "$PID" 2>/dev/null; rm -rf "$WORK"' EXIT
if [ -z "${SMOKE_BASE:-}" ]; then
  BIN="${MAPMAE_SERVER_BIN:-target/release/mapmae-server}"
  [ -x "$BIN" ] || cargo build --release --bin mapmae-server
  "$BIN" --port "$PORT" >"$WORK/server.log" 2>&1 &
  PID=$!
else
  : >"$WORK/server.log"
fi
for _ in $(seq 1 120); do
  curl -sf "$BASE/health" >/dev/null 2>&1 && break
  [ -z "${PID:-}" ] || kill -0 "$PID" 2>/dev/null || { cat "$WORK/server.log"; echo "server died"; exit 1; }
  sleep 0.5
done
fail() { echo "FAIL: $*"; cat "$WORK/server.log" | tail -20; exit 1; }
pass=0
check() { # name, expected status, actual status
  [ "$2" = "$3" ] || fail "$1: expected HTTP $2, got $3"
  pass=$((pass + 1)); echo "ok   $1 ($3)"
}
size_at_least() { # name, file, bytes
  local n; n=$(wc -c <"$2"); [ "$n" -ge "$3" ] || fail "$1: output is $n bytes, expected >= $3"
}
MAP=tests/fixtures/maps/smoke_map.png
code() { curl -s -o "$1" -w '%{http_code}' "${@:2}"; }

check "GET /live" 200 "$(code "$WORK/live" "$BASE/live")"
check "GET /health" 200 "$(code "$WORK/health" "$BASE/health")"
check "GET /info" 200 "$(code "$WORK/info.json" "$BASE/info")"
grep -q '"sha256"' "$WORK/info.json" || fail "/info has no model checksum"
check "GET /metrics" 200 "$(code "$WORK/metrics" "$BASE/metrics")"
grep -q mapmae_queue_size "$WORK/metrics" || fail "/metrics lacks mapmae_queue_size"
check "GET /docs/" 200 "$(code "$WORK/docs" "$BASE/docs/")"
check "GET /openapi.json" 200 "$(code "$WORK/openapi.json" "$BASE/openapi.json")"

check "POST /v1/inpaint (png, fov_rings=2)" 200 \
  "$(code "$WORK/out.png" --data-binary @"$MAP" -H 'content-type: image/png' "$BASE/v1/inpaint?fov_rings=2")"
size_at_least "inpaint png" "$WORK/out.png" 500
head -c 8 "$WORK/out.png" | od -An -tx1 | grep -q "89 50 4e 47" || fail "inpaint did not return a PNG"
check "POST /v1/uncertainty (png heatmap)" 200 \
  "$(code "$WORK/heat.png" --data-binary @"$MAP" -H 'content-type: image/png' "$BASE/v1/uncertainty?fov_rings=3&n=4&seed=1")"
size_at_least "uncertainty heatmap" "$WORK/heat.png" 500

B64=$(base64 -w0 "$MAP")
printf '{"image":"%s","mask":{"mode":"fov_rings","rings":1}}' "$B64" >"$WORK/req.json"
check "POST /v1/inpaint (json)" 200 "$(code "$WORK/inpaint.json" -H 'content-type: application/json' --data-binary @"$WORK/req.json" "$BASE/v1/inpaint")"
grep -q '"composite_png"' "$WORK/inpaint.json" || fail "inpaint JSON lacks composite_png"
printf '{"image":"%s","mask":{"mode":"fov_rings","rings":2},"n":4,"sigma":0.05,"seed":3}' "$B64" >"$WORK/unc.json"
check "POST /v1/uncertainty (json)" 200 "$(code "$WORK/unc.out" -H 'content-type: application/json' --data-binary @"$WORK/unc.json" "$BASE/v1/uncertainty")"
grep -q '"variance_f32"' "$WORK/unc.out" || fail "uncertainty JSON lacks variance_f32"
size_at_least "uncertainty json" "$WORK/unc.out" $((224 * 224 * 4 * 4 / 3))

check "POST /v1/occupancy/predict (grid)" 200 "$(code "$WORK/grid.out" -H 'content-type: application/json' --data-binary @tests/fixtures/maps/smoke_grid.json "$BASE/v1/occupancy/predict")"
grep -q '"resolution":0.05' "$WORK/grid.out" || fail "grid answer lost its georeferencing"

printf '{"map":{"image":"%s"},"robot":{"x":40,"y":40},"goal":{"x":180,"y":180},"max_step":20}' "$B64" >"$WORK/nav.json"
check "POST /v1/plan/navigate" 200 "$(code "$WORK/nav.out" -H 'content-type: application/json' --data-binary @"$WORK/nav.json" "$BASE/v1/plan/navigate")"
grep -q '"waypoint"' "$WORK/nav.out" || fail "navigate answer lacks a waypoint"
printf '{"map":{"image":"%s"},"robots":[{"x":40,"y":40},{"x":60,"y":150},{"x":150,"y":60}],"algorithm":"kmeans_u"}' "$B64" >"$WORK/exp.json"
check "POST /v1/plan/explore" 200 "$(code "$WORK/exp.out" -H 'content-type: application/json' --data-binary @"$WORK/exp.json" "$BASE/v1/plan/explore")"
grep -q '"targets"' "$WORK/exp.out" || fail "explore answer lacks targets"

# Bad input: documented statuses with the JSON error shape, and still serving afterwards.
check "garbage png -> 400" 400 "$(code "$WORK/e1" --data-binary 'not a png' -H 'content-type: image/png' "$BASE/v1/inpaint")"
grep -q '"error_type":"bad_request"' "$WORK/e1" || fail "garbage png error body"
check "text body -> 415" 415 "$(code "$WORK/e2" --data-binary 'hi' -H 'content-type: text/plain' "$BASE/v1/inpaint")"
check "bad rings -> 422" 422 "$(code "$WORK/e3" --data-binary @"$MAP" -H 'content-type: image/png' "$BASE/v1/inpaint?fov_rings=7")"
head -c $((50 * 1024 * 1024)) /dev/zero >"$WORK/big.bin"
check "50 MB body -> 413" 413 "$(code "$WORK/e4" --data-binary @"$WORK/big.bin" -H 'content-type: image/png' "$BASE/v1/inpaint")"
check "unknown route -> 404" 404 "$(code "$WORK/e5" "$BASE/v2/nothing")"
check "still serving" 200 "$(code "$WORK/live2" "$BASE/health")"

if [ -n "${PID:-}" ]; then
  kill -TERM "$PID"
  wait "$PID" || fail "server did not exit cleanly on SIGTERM"
  PID=
fi
echo "smoke: $pass passed, 0 failed"
