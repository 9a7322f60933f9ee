#!/usr/bin/env bash
# The tuning grid of the fair Table II comparison (docs/findings.md, "Baselines that learn what
# their inputs decide"): O160R26, quick preset, on the embedded default dataset. Every model gets
# the same cells, dropout {its reference value, 0} x class weighting {none, the references'},
# at seed 1; validation RE at seed 1 selects a cell per model (`ksgn table`'s variants.md); the
# selected cells (SGFN dropout 0, SGPN as the reference, KSGN dropout 0, all without class
# weights) are trained at seeds 2 and 3, and so is SGPN with dropout 0 and its mask as indicators.
# SGPN's grid reads its union mask as indicators (sgpn::MaskEncoding::OneHot); KSGN trains with
# deep supervision. Also SGFN's dropout left out one layer kind at a time, and SGPN with the
# reference's mask channel.
# Then `ksgn table` writes results/tuning/variants.md. Finished runs are skipped (a rerun resumes).
#   scripts/tuning-grid.sh [OUT=runs/tuning]
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KSGN:-target/release/ksgn}
OUT=${1:-runs/tuning}
DATA=${DATA:-data/synth-default}
KG=results/kg/o160r26-external.safetensors
PY=.venv/bin/python
mkdir -p "$OUT/o160r26"
cell() { # name model seed key=value...
  local name=$1 model=$2 seed=$3; shift 3
  local dir=$OUT/o160r26/$name
  if [ -f "$dir/eval-test/metrics.json" ]; then echo "[grid] $name: done"; return; fi
  local extra=()
  [ "$model" = ksgn ] && extra=(--kg external --knowledge-graph "$KG")
  mkdir -p "$dir"
  "$K" train --print-config --model "$model" --preset quick --setting o160r26 --data "$DATA" --seed "$seed" \
      --out "$dir" "${extra[@]}" > "$dir/requested.toml"
  "$PY" - "$dir/requested.toml" "$@" <<'PY'
import re, sys
path, edits = sys.argv[1], sys.argv[2:]
s = open(path).read()
for e in edits:
    key, value = e.split("=", 1)
    s, n = re.subn(rf"^{re.escape(key)} = .*$", f"{key} = {value}", s, flags=re.M)
    if n == 0:  # a key written only when it is not its default: add it to [model]
        s = s.replace("[model]\n", f"[model]\n{key} = {value}\n", 1)
open(path, "w").write(s)
PY
  local t0; t0=$(date +%s)
  "$K" train --config "$dir/requested.toml" --progress-lines > "$dir.log" 2>&1
  "$K" eval --checkpoint "$dir" --split test > "$dir.eval.log" 2>&1
  echo "[grid] $name: $(( $(date +%s) - t0 )) s"
}
D0_SGFN=(atten_dropout=0.0 gnn_dropout=0.0 classifier_dropout=0.0)
for w in none reference; do
  W=class_weighting=\"$w\"
  cell sgfn-dref-w$w-s1 sgfn 1 "$W"
  cell sgfn-d0-w$w-s1 sgfn 1 "${D0_SGFN[@]}" "$W"
  cell sgpn1h-dref-w$w-s1 sgpn 1 mask_encoding=\"one_hot\" "$W"
  cell sgpn1h-d0-w$w-s1 sgpn 1 mask_encoding=\"one_hot\" classifier_dropout=0.0 "$W"
  cell ksgnds-d0-w$w-s1 ksgn 1 deep_supervision=true "$W"
  cell ksgnds-d05-w$w-s1 ksgn 1 deep_supervision=true dropout=0.5 "$W"
done
for s in 2 3; do
  cell sgfn-d0-wnone-s$s sgfn $s "${D0_SGFN[@]}"
  cell sgpn-dref-wnone-s$s sgpn $s
  cell sgpn1h-d0-wnone-s$s sgpn $s mask_encoding=\"one_hot\" classifier_dropout=0.0
  cell ksgnds-d0-wnone-s$s ksgn $s deep_supervision=true
done
cell sgfn-atten0 sgfn 1 atten_dropout=0.0
cell sgfn-gnn0 sgfn 1 gnn_dropout=0.0
cell sgfn-cls0 sgfn 1 classifier_dropout=0.0
cell sgpn-dref-wnone-s1 sgpn 1
cell sgpn-d0-wnone-s1 sgpn 1 classifier_dropout=0.0
"$K" table --runs "$OUT/o160r26" --reference none --out "$OUT"
echo "[grid] variants.md in $OUT"
