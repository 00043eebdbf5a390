#!/usr/bin/env bash
# The paper-faithful reproduction (docs/results.md, sections 2 and 3): navigation to the frontier
# of the predicted view at every horizon, and aerial multi-robot exploration at the paper's sizes.
# Against a running server; from the repository root:
#
#   cargo run --release --bin mapmae-server &       # the default model, port 8080
#   bash docs/results/run-paper.sh                  # results in docs/results/mapmae-small-v2/paper/
#   MODEL=nearest PORT=8091 bash docs/results/run-paper.sh   # navigation against `--model nearest`
#
# MODEL names the output folder only; each study folder's model.json records the model whose
# rows it holds, and a study refuses to resume a folder another model wrote (v1's results are in
# docs/results/mapmae-small/, the first model's in mapmae-small-v1/).
# Every study appends one CSV row per finished run and skips finished runs when rerun, so an
# interrupted script is resumed by starting it again. Each study's wall time goes to
# $OUT/timings.txt. CONCURRENCY runs are in flight at once (the server batches their forwards).
set -euo pipefail
MODEL=${MODEL:-mapmae-small-v2}
PORT=${PORT:-8080}
CONCURRENCY=${CONCURRENCY:-4}
SERVER=http://127.0.0.1:$PORT
OUT=docs/results/$MODEL/paper
mkdir -p "$OUT"
cargo build --release -p mapmae-clients --bin mapmae-explore --bin mapmae-navigate
bin=target/release
timed() {
  local name=$1
  shift
  local t0
  t0=$(date +%s)
  "$@" --server "$SERVER" --concurrency "$CONCURRENCY" --quiet > /dev/null
  echo "$name $(( $(date +%s) - t0 )) s" >> "$OUT/timings.txt"
}
# Navigation: the paper's 20 pairs on the 5 largest validation maps (R2V doors open), then 100
# pairs on the 25 largest for the confidence intervals; horizons 1, 2, 3 rings and all.
timed navigate-20 $bin/mapmae-navigate --nav-maps 5 --pairs 20 --horizon 1,2,3,all \
  --out "$OUT/navigate"
timed navigate-100 $bin/mapmae-navigate --nav-maps 25 --pairs 100 --horizon 1,2,3,all \
  --out "$OUT/navigate-100"
# Exploration (skipped for the baseline, whose KMeans-U2 variance means nothing): aerial, 50
# validation maps x 10 runs x the four algorithms (KMeans-U2 in its default reading, weighted by
# uncertainty), then KMeans-U2's three readings beside KMeans-U on 10 maps x 2 runs (the
# non-zero and quantile readings revisit explored cells at 9 forwards a step, so they are run
# smaller, with a 60-step cap).
if [ "$MODEL" != nearest ]; then
  timed explore $bin/mapmae-explore --maps-limit ${MAPS:-50} --runs ${RUNS:-10} \
    --u2-rules weighted --out "$OUT/explore"
  timed explore-u2 $bin/mapmae-explore --maps-limit ${U2_MAPS:-10} --runs ${U2_RUNS:-2} \
    --algorithms kmeans_u,kmeans_u2 --u2-rules weighted,non_zero,quantile --max-steps 60 \
    --out "$OUT/explore-u2"
fi
for f in "$OUT"/*/*.md; do echo "== $f"; cat "$f"; done
cat "$OUT/timings.txt"
