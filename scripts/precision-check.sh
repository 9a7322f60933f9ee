#!/usr/bin/env bash
# What bf16 inference costs in accuracy: evaluates every
# committed run that ships a checkpoint (results/runs/<setting>/<run>/checkpoints: seed 1 of each
# Table II run) on the study's test split at fp32 and at bf16, checks that the fp32 evaluation
# equals the committed eval-test/metrics.json, and writes a table of the differences.
#
#   scripts/precision-check.sh [DATASET] [OUT.md]
#     DATASET  the study's dataset root (default data/synth-default; written by
#              `ksgn synth --preset default` when absent, as `ksgn reproduce` does)
#     OUT.md   default results/precision.md
#
# Needs the release binary (`cargo build --release -p ksgn`) or KSGN=path/to/ksgn; RUNS=folder
# replaces results/runs (its <setting>/<run>/ layout).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA=${1:-data/synth-default}
OUT=${2:-results/precision.md}
RUNS=${RUNS:-results/runs}
KSGN=${KSGN:-target/release/ksgn}
[ -x "$KSGN" ] || { echo "[precision-check] $KSGN not found: cargo build --release -p ksgn" >&2; exit 1; }
say() { printf '[precision-check] %s\n' "$*"; }

if [ ! -f "$DATA/3RScan.json" ]; then
    say "writing the default dataset to $DATA"
    "$KSGN" synth --preset default --out "$DATA" --quiet >/dev/null
fi
WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT

load_start=$(cut -d' ' -f1 /proc/loadavg)
runs=()
for ckpt in "$RUNS"/*/*/checkpoints; do
    [ -d "$ckpt" ] && runs+=("$(dirname "$ckpt")")
done
[ "${#runs[@]}" -gt 0 ] || { say "no run with a checkpoint under $RUNS/<setting>/<run>" >&2; exit 1; }

for run in "${runs[@]}"; do
    name=${run#"$RUNS"/}
    for p in fp32 bf16; do
        t0=$EPOCHREALTIME
        "$KSGN" eval --checkpoint "$run" --data "$DATA" --precision "$p" --out "$WORK/$name/$p" >/dev/null
        echo "$t0 $EPOCHREALTIME" > "$WORK/$name/$p/seconds"
    done
    cmp -s "$WORK/$name/fp32/metrics.json" "$run/eval-test/metrics.json" \
        || { say "$name: the fp32 evaluation differs from the committed $run/eval-test/metrics.json" >&2; exit 1; }
    say "$name evaluated at fp32 (as committed) and bf16"
done

bf16_gemm=no
grep -qwE 'avx512_bf16|amx_bf16' /proc/cpuinfo 2>/dev/null && bf16_gemm=yes
python3 - "$WORK" "$OUT" "$bf16_gemm" "$(nproc)" "$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)" \
    "$load_start $(cut -d' ' -f1 /proc/loadavg)" "$RUNS" "${runs[@]}" <<'PY'
import json, os, sys
work, out, gemm, nproc, cpu, load, root, *runs = sys.argv[1:]
keys = [("obj_at_1", "Obj@1"), ("obj_at_5", "Obj@5"), ("re", "RE"), ("re_single", "RE_single")]
rows, worst = [], 0.0
for run in runs:
    name = run.removeprefix(root + "/")
    m = {p: json.load(open(os.path.join(work, name, p, "metrics.json"))) for p in ("fp32", "bf16")}
    span = lambda p: [float(t) for t in open(os.path.join(work, name, p, "seconds")).read().split()]
    s = {p: span(p)[1] - span(p)[0] for p in ("fp32", "bf16")}
    cells = []
    for k, _ in keys:
        a, b = 100 * m["fp32"][k], 100 * m["bf16"][k]
        if k in ("obj_at_1", "re"):
            worst = max(worst, abs(b - a))
        cells.append(f"{a:.2f} / {b:.2f} ({b - a:+.2f})")
    rows.append(f"| {name} | " + " | ".join(cells) + f" | {s['fp32']:.1f} | {s['bf16']:.1f} |")
head = "| run | " + " | ".join(f"{n} fp32 / bf16 (Δ)" for _, n in keys) + " | s fp32 | s bf16 |"
text = f"""<!-- Written by scripts/precision-check.sh (ksgn eval --precision fp32|bf16 of every committed
run with a checkpoint, on the study's test split); {cpu}, nproc {nproc}. -->

# bf16 inference against fp32 (study test split)

Each committed checkpoint (seed 1 of every Table II run) evaluated twice on the test split of the
embedded default dataset: `ksgn eval --precision fp32` (identical to the committed
`eval-test/metrics.json`, checked) and `--precision bf16` (bf16 weights and activations, f32
accumulation). Percent; Δ = bf16 − fp32. The target: Obj@1 and RE within 0.5 points of fp32.

{head}
|---|---|---|---|---|---:|---:|
""" + "\n".join(rows) + f"""

Largest |Δ| of Obj@1 and RE over the runs: {worst:.2f} points: {"within" if worst <= 0.5 else "NOT within"} 0.5 points.

Seconds are one evaluation each (the whole test split, start-up included; load average at the
start and the end {" → ".join(load.split())}). This CPU has a bf16
GEMM (AVX-512-BF16 or AMX): {gemm}. Without one libtorch emulates bf16 and it is slower than fp32,
so only the accuracy columns carry over to a machine with one.
"""
tmp = out + ".tmp"
with open(tmp, "w") as f:
    f.write(text)
os.replace(tmp, out)
print(f"[precision-check] largest |Δ| of Obj@1 and RE: {worst:.2f} points; wrote {out}")
PY
