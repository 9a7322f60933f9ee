#!/usr/bin/env bash
# The tuning grid of the study (docs/findings.md, "Baselines that learn what their inputs
# decide"): O160R26, quick preset, on the study's dataset. Every model gets the same cells,
# dropout {its reference value, 0} x class weighting {none, the references'}, at seed 1; KSGN
# trains with deep supervision, as in Table II; SGPN's cells read the union mask as the reference's
# one value channel, and one more cell reads it as two indicator channels
# (sgpn::MaskEncoding::OneHot). The cell each model's Table II row trains (SGPN with the indicators
# and the reference's dropout, SGFN and KSGN with dropout 0, none with class weighting) is the
# study's own run (results/runs/o160r26, seeds 1-3), so only the other cells train here.
# `ksgn table` then writes OUT/variants.md over both: validation RE of seed 1 selects a cell per model. Finished runs are
# skipped (a rerun resumes).
#   [JOBS=2] scripts/tuning-grid.sh [OUT=results/tuning]
set -euo pipefail
cd "$(dirname "$0")/.."
K=${KSGN:-target/release/ksgn}
OUT=${1:-results/tuning}
RECORD=${RECORD:-results/runs/o160r26}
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
JOBS=${JOBS:-2}
par() { # a cell in the background, at most JOBS at once
  cell "$@" &
  if [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; then wait -n; fi
}
DREF_SGFN=(atten_dropout=0.5 gnn_dropout=0.5 classifier_dropout=0.3)
VALUE=mask_encoding=\"value\"
for w in none reference; do
  W=class_weighting=\"$w\"
  par sgfn-dref-w$w-s1 sgfn 1 "${DREF_SGFN[@]}" "$W"
  par sgpn-d0-w$w-s1 sgpn 1 classifier_dropout=0.0 "$W" "$VALUE"
  par sgpn-dref-w$w-s1 sgpn 1 "$W" "$VALUE"
  par ksgnds-d05-w$w-s1 ksgn 1 deep_supervision=true dropout=0.5 "$W"
done
W=class_weighting=\"reference\"
par sgfn-d0-wreference-s1 sgfn 1 "$W"
par ksgnds-d0-wreference-s1 ksgn 1 deep_supervision=true "$W"
wait
"$K" table --runs "$OUT/o160r26" "$RECORD"/sgpn-seed* "$RECORD"/sgfn-seed* "$RECORD"/ksgn-deep-external-seed* \
    --reference none --out "$OUT"
echo "[grid] variants.md in $OUT"
