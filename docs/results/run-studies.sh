#!/usr/bin/env bash
# The earlier protocols of the three studies (docs/results.md keeps them as a secondary result:
# fixed 32-move navigation steps, ground robots deployed together, KMeans-U2 on the 0.9 variance
# quantile, R2V doors closed); the paper's protocols are run-paper.sh. Writes into
# docs/results/<model>/. Usage (from the repository root):
#
#   cargo run --release --bin mapmae-server &            # the default model, port 8080
#   bash docs/results/run-studies.sh                     # results in docs/results/mapmae-small-v2/
#   MODEL=nearest PORT=8091 bash docs/results/run-studies.sh   # against `--model nearest`
#
# MODEL names the output folder only; each study folder's model.json records the model whose
# rows it holds, and a study refuses to resume a folder another model wrote (v1's results are in
# docs/results/mapmae-small/, the first model's in mapmae-small-v1/).
# Every study appends one CSV row per finished run and skips finished runs when rerun, so an
# interrupted script can simply be started again. The settings are the ones docs/results.md
# reports; they are smaller than the paper's (see there) so that the whole script finishes
# in about half an hour on a 2-core machine.
set -euo pipefail
MODEL=${MODEL:-mapmae-small-v2}
PORT=${PORT:-8080}
SERVER=http://127.0.0.1:$PORT
OUT=docs/results/$MODEL
cargo build --release -p mapmae-clients --bin mapmae-fov --bin mapmae-explore --bin mapmae-navigate
bin=target/release
# 1. FoV expansion: every map of the validation split, rings 1-3.
$bin/mapmae-fov --server "$SERVER" --out "$OUT/fov" --quiet > /dev/null
# 2. Navigation: 20 start-goal pairs on the 5 largest connected validation maps, then on the 5
#    largest of 20 generated floor plans.
old_nav="--horizon all --max-step 32 --r2v-doors closed"
$bin/mapmae-navigate --server "$SERVER" $old_nav --out "$OUT/navigate" --quiet > /dev/null
$bin/mapmae-navigate --server "$SERVER" $old_nav --procgen 20 --out "$OUT/navigate-procgen" \
  --quiet > /dev/null
# 3. Exploration (skipped for the baseline, whose KMeans-U2 variance means nothing): 17 of the
#    34 connected validation maps x 3 runs, then 16 generated floor plans x 2 runs, 4 algorithms,
#    60-step cap.
if [ "$MODEL" != nearest ]; then
  old_explore="--motion ground --u2-rules quantile --r2v-doors closed"
  $bin/mapmae-explore --server "$SERVER" $old_explore --maps-limit 17 --runs 3 --max-steps 60 \
    --out "$OUT/explore" --quiet > /dev/null
  $bin/mapmae-explore --server "$SERVER" $old_explore --procgen 16 --runs 2 --max-steps 60 \
    --out "$OUT/explore-procgen" --quiet > /dev/null
fi
for f in "$OUT"/*/*.md; do echo "== $f"; cat "$f"; done
