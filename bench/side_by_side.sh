#!/usr/bin/env bash
# Side-by-side serving benchmark: mapmae-server against the FastAPI + transformers peer
# (../shared/peer/server.py), on the same weights and the same 224x224 map, driven by the same
# neutral load generator (wrk: closed loop, keep-alive, one connection per client), each run
# doing one server and then the other, so a noisy shared machine slows both alike. Loopback
# only; every wrk run is bounded by SECONDS.
#
#   bench/side_by_side.sh [RUNS] [SECONDS]
#
# Cases: /v1/inpaint?fov_rings=2 on MODEL at 1, 8 and 64 clients; /v1/uncertainty n=8 at 1 and 8
# clients; /v1/inpaint on ViT-L-shaped random weights at 1 and 8 clients. Prints the median over
# RUNS of each number and the ratios ours / peer (req/s: higher is better for us; latency and
# RSS: lower), then the uncertainty-to-inpaint latency ratio of each server.
#
# Environment:
#   VENV        the peer's Python venv (made by ../shared/peer/setup.sh)   [/work/venv-torch]
#   PEER_DIR    the folder holding server.py and post.lua                  [<checkout>/../shared/peer]
#   MODEL       the weights both serve                                     [weights/mapmae-small]
#   LARGE       ViT-L-shaped weights; written once with mapmae-random-weights when absent
#                                                                          [$TMPDIR/mapmae-vitl-random]
#   MAP         the map both get                                           [tests/fixtures/maps/smoke_map.png]
#   CASES       which cases to run, a subset of "inpaint uncertainty large"
#   LARGE_SECS  seconds per ViT-L run (a ViT-L forward takes seconds)        [max(SECONDS, 30)]
#   SERVER_BIN  [target/release/mapmae-server]; RUST_ARGS, PEER_ARGS: extra server flags
#   OUT         where the raw result lines go                              [$TMPDIR/mapmae-side-by-side]
# Needs wrk (apt-get install wrk) and a release build (cargo build --release).
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
RUNS=${1:-3}
SECS=${2:-10}
LARGE_SECS=${LARGE_SECS:-$((SECS > 30 ? SECS : 30))}
TMP=${TMPDIR:-/tmp}
VENV=${VENV:-/work/venv-torch}
PEER_DIR=${PEER_DIR:-$ROOT/../shared/peer}
MODEL=${MODEL:-$ROOT/weights/mapmae-small}
LARGE=${LARGE:-$TMP/mapmae-vitl-random}
MAP=${MAP:-$ROOT/tests/fixtures/maps/smoke_map.png}
CASES=${CASES:-inpaint uncertainty large}
BIN=${SERVER_BIN:-$ROOT/target/release/mapmae-server}
OUT=${OUT:-$TMP/mapmae-side-by-side}
INPAINT='/v1/inpaint?fov_rings=2'
UNCERTAINTY='/v1/uncertainty?fov_rings=2&n=8'

for need in wrk curl python3; do
  command -v "$need" >/dev/null || { echo "side_by_side: needs $need" >&2; exit 2; }
done
[ -x "$BIN" ] || { echo "side_by_side: no $BIN; run cargo build --release" >&2; exit 2; }
[ -x "$VENV/bin/python" ] || { echo "side_by_side: no peer venv at $VENV (../shared/peer/setup.sh)" >&2; exit 2; }
[ -f "$PEER_DIR/server.py" ] || { echo "side_by_side: no peer at $PEER_DIR" >&2; exit 2; }
mkdir -p "$OUT"
RAW="$OUT/results.txt"
: >"$RAW"
export MAP_PNG=$MAP

if [[ " $CASES " == *" large "* && ! -f "$LARGE/model.safetensors" ]]; then
  echo "writing ViT-L-shaped random weights to $LARGE" >&2
  "$ROOT/target/release/mapmae-random-weights" --size large --out "$LARGE" >&2
fi

freeport() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
waitup() { for _ in $(seq 1 600); do curl -sf "http://127.0.0.1:$1/health" >/dev/null && return 0; sleep 0.5; done; return 1; }
# Resident memory of a server and its children (uvicorn workers), MiB.
rss() { ps -o rss= --pid "$1" --ppid "$1" | awk '{s+=$1} END {printf "%.0f", s/1024}'; }

SERVER_PID=
# Stops the server; one still draining requests wrk gave up on gets 20 s, then SIGKILL.
stop() {
  if [ -n "$SERVER_PID" ]; then
    kill -TERM "$SERVER_PID" 2>/dev/null || true
    for _ in $(seq 1 40); do kill -0 "$SERVER_PID" 2>/dev/null || break; sleep 0.5; done
    kill -KILL "$SERVER_PID" 2>/dev/null || true
    wait "$SERVER_PID" 2>/dev/null || true
    SERVER_PID=
  fi
}
trap stop EXIT

# start SIDE MODEL_DIR PORT: starts one server in the background, waits until it is ready.
start() {
  local side=$1 model=$2 port=$3
  if [ "$side" = ours ]; then
    # shellcheck disable=SC2086
    "$BIN" --model "$model" --port "$port" ${RUST_ARGS:-} >"$OUT/ours.log" 2>&1 &
  else
    # shellcheck disable=SC2086
    "$VENV/bin/python" "$PEER_DIR/server.py" --model-dir "$model" --host 127.0.0.1 --port "$port" \
      ${PEER_ARGS:---threads 2 --workers 1} >"$OUT/peer.log" 2>&1 &
  fi
  SERVER_PID=$!
  waitup "$port" || { echo "side_by_side: $side server did not come up:" >&2; tail "$OUT/$side.log" >&2; exit 1; }
  # One request each way first, so neither side's first-call costs land in a measurement.
  # (`warm` is local: bash scoping is dynamic, and a loop variable named like the caller's
  # endpoint once made every case measure the last warm-up endpoint instead of its own.)
  local warm
  for warm in "$INPAINT" "$UNCERTAINTY"; do
    curl -sf -o /dev/null --data-binary "@$MAP" -H 'content-type: image/png' "http://127.0.0.1:$port$warm" \
      || { echo "side_by_side: $side refused $warm" >&2; exit 1; }
  done
}

# measure CASE SIDE PORT ENDPOINT CLIENTS...: one wrk run per client count, a line each in RAW.
measure() {
  local case=$1 side=$2 port=$3 ep=$4
  shift 4
  for c in "$@"; do
    local secs=$SECS
    [ "$case" = large ] && secs=$LARGE_SECS
    line=$(wrk -t1 -c"$c" -d"${secs}s" --timeout 60s -s "$PEER_DIR/post.lua" "http://127.0.0.1:$port$ep" 2>&1 | grep RESULT) \
      || { echo "side_by_side: wrk failed for $case $side c=$c" >&2; exit 1; }
    echo "case=$case side=$side c=$c ${line#RESULT } rss_mib=$(rss "$SERVER_PID") endpoint=$ep" | tee -a "$RAW" >&2
  done
}

# one CASE MODEL_DIR ENDPOINT CLIENTS...: ours then the peer, once.
one() {
  local case=$1 model=$2 ep=$3
  shift 3
  for side in ours peer; do
    local port
    port=$(freeport)
    start "$side" "$model" "$port"
    measure "$case" "$side" "$port" "$ep" "$@"
    stop
  done
}

echo "side_by_side: $RUNS runs x ${SECS}s, $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg)" >&2
for run in $(seq 1 "$RUNS"); do
  echo "run $run of $RUNS" >&2
  for case in $CASES; do
    case $case in
      inpaint) one inpaint "$MODEL" "$INPAINT" 1 8 64 ;;
      uncertainty) one uncertainty "$MODEL" "$UNCERTAINTY" 1 8 ;;
      large) one large "$LARGE" "$INPAINT" 1 8 ;;
      *) echo "side_by_side: unknown case $case" >&2; exit 2 ;;
    esac
  done
done

python3 - "$RAW" <<'PY'
import statistics, sys
rows = {}
for line in open(sys.argv[1]):
    kv = dict(f.split("=", 1) for f in line.split())
    rows.setdefault((kv["case"], int(kv["c"]), kv["side"]), []).append(kv)

def med(case, c, side, key):
    vals = [float(r[key]) for r in rows.get((case, c, side), [])]
    return statistics.median(vals) if vals else float("nan")

names = {"inpaint": "inpaint fov_rings=2", "uncertainty": "uncertainty n=8", "large": "inpaint, ViT-L random"}
print("| case | clients | ours req/s | peer req/s | req/s ratio | ours p50 ms | peer p50 ms | p50 ratio "
      "| ours p99 ms | peer p99 ms | p99 ratio | ours RSS MiB | peer RSS MiB | non-2xx ours/peer |")
print("|" + "---|" * 14)
for case in ["inpaint", "uncertainty", "large"]:
    for c in sorted({k[1] for k in rows if k[0] == case}):
        m = lambda side, key: med(case, c, side, key)
        ratio = lambda key: m("ours", key) / m("peer", key) if m("peer", key) else float("nan")
        print(f"| {names[case]} | {c} | {m('ours','req_s'):.1f} | {m('peer','req_s'):.1f} | {ratio('req_s'):.2f} "
              f"| {m('ours','p50_ms'):.1f} | {m('peer','p50_ms'):.1f} | {ratio('p50_ms'):.2f} "
              f"| {m('ours','p99_ms'):.1f} | {m('peer','p99_ms'):.1f} | {ratio('p99_ms'):.2f} "
              f"| {m('ours','rss_mib'):.0f} | {m('peer','rss_mib'):.0f} "
              f"| {m('ours','non2xx'):.0f}/{m('peer','non2xx'):.0f} |")
if any(k[0] == "uncertainty" for k in rows) and any(k[0] == "inpaint" for k in rows):
    for side in ["ours", "peer"]:
        u, i = med("uncertainty", 1, side, "p50_ms"), med("inpaint", 1, side, "p50_ms")
        print(f"\n{side}: uncertainty n=8 p50 / inpaint p50 at 1 client = {u:.1f} / {i:.1f} ms = {u / i:.2f}")
PY
