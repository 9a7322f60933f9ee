#!/usr/bin/env bash
# Where SGPN loses the direction of a viewpoint pair (docs/findings.md, "Baselines that learn what
# their inputs decide"): the study's SGPN (results/runs/o160r26/sgpn-seed*) against the same
# config without TripletGCN layers (gcn_layers = 0: the predicate head reads the union encodings),
# trained here at seeds 1-3; the read-outs of the edge_direction example (left against right at
# every stage of the network) for seed 1 of both (the record keeps seed 1's weights only); and
# `ksgn table` over both rows and the study's SGFN (variants.md: each row over its seeds, its
# difference to SGFN with the two-level interval).
#   scripts/sgpn-direction.sh [OUT=results/sgpn-direction]
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KSGN:-target/release/ksgn}
OUT=${1:-results/sgpn-direction}
STUDY=${STUDY:-results/runs/o160r26}
RECORD=$STUDY/sgpn-seed1
DATA=${DATA:-data/synth-default}
for seed in 1 2 3; do
  RUN=$OUT/o160r26/sgpn-no-gcn-seed$seed
  [ -f "$RUN/eval-test/metrics.json" ] && continue
  mkdir -p "$RUN"
  "$K" train --print-config --model sgpn --preset quick --setting o160r26 --data "$DATA" --seed "$seed" --out "$RUN" \
    | sed 's/^gcn_layers = .*/gcn_layers = 0/' > "$RUN/requested.toml"
  grep -q '^gcn_layers = 0$' "$RUN/requested.toml"
  "$K" train --config "$RUN/requested.toml" --progress-lines > "$RUN.log" 2>&1
  "$K" eval --checkpoint "$RUN" --split test > "$RUN.eval.log" 2>&1
done
RUN=$OUT/o160r26/sgpn-no-gcn-seed1
CACHE=${CACHE:-$(sed -n 's/^data = "\(.*\)"$/\1/p' "$RECORD/config.toml")}  # the prep cache the record names
cargo build --release -q -p ksgn-run --example edge_direction
{
  for r in "$RECORD" "$RUN"; do
    target/release/examples/edge_direction "$r" "$CACHE"
    echo
  done
  echo "Written by \`scripts/sgpn-direction.sh\`; every row over its seeds: \`variants.md\`."
} > "$OUT/README.md"
"$K" table --runs "$OUT/o160r26" "$STUDY"/sgpn-seed* "$STUDY"/sgfn-seed* --reference none --out "$OUT" > /dev/null
echo "[sgpn-direction] $OUT/README.md"
