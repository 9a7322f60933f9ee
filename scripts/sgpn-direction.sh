#!/usr/bin/env bash
# Where SGPN loses the direction of a viewpoint pair (docs/findings.md, "Baselines that learn what
# their inputs decide"): the study's SGPN (results/runs/o160r26/sgpn-seed1) against the same
# config without TripletGCN layers (gcn_layers = 0: the predicate head reads the union encodings),
# trained here at seed 1; then, for both, the read-outs of the edge_direction example (left
# against right at every stage of the network) and the per-predicate scores of `ksgn eval`.
#   scripts/sgpn-direction.sh [OUT=results/sgpn-direction]
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KSGN:-target/release/ksgn}
OUT=${1:-results/sgpn-direction}
RECORD=${RECORD:-results/runs/o160r26/sgpn-seed1}
DATA=${DATA:-data/synth-default}
RUN=$OUT/o160r26/sgpn-no-gcn-seed1
mkdir -p "$RUN"
if [ ! -f "$RUN/eval-test/metrics.json" ]; then
  "$K" train --print-config --model sgpn --preset quick --setting o160r26 --data "$DATA" --seed 1 --out "$RUN" \
    | sed 's/^gcn_layers = .*/gcn_layers = 0/' > "$RUN/requested.toml"
  grep -q '^gcn_layers = 0$' "$RUN/requested.toml"
  "$K" train --config "$RUN/requested.toml" --progress-lines > "$RUN.log" 2>&1
  "$K" eval --checkpoint "$RUN" --split test > "$RUN.eval.log" 2>&1
fi
CACHE=${CACHE:-$(sed -n 's/^data = "\(.*\)"$/\1/p' "$RECORD/config.toml")}  # the prep cache the record names
cargo build --release -q -p ksgn-run --example edge_direction
{
  for r in "$RECORD" "$RUN"; do
    target/release/examples/edge_direction "$r" "$CACHE"
    echo
  done
  echo "Written by \`scripts/sgpn-direction.sh\`."
} > "$OUT/README.md"
echo "[sgpn-direction] $OUT/README.md"
