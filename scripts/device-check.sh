#!/usr/bin/env bash
# The GPU check of `--device`: trains SGPN, SGFN and KSGN (quick widths,
# external graph for KSGN) for a few iterations on the CPU and on CUDA from the same seed and
# compares the per-iteration losses of train.jsonl, then evaluates each CUDA run on the CUDA
# device. Dropout is set to 0 and the initial weights are drawn on the CPU whatever the device,
# so the first loss is computed from identical weights on identical data; later losses drift
# apart by floating-point order only, so they get a looser tolerance. On a machine where libtorch sees no GPU it says so and exits 0, having
# compared nothing.
#
#   scripts/device-check.sh [cuda:N] [iterations]        (default cuda:0, 5 iterations)
#
# Needs the release binary (`cargo build --release -p ksgn`) or KSGN=path/to/ksgn.
set -euo pipefail
cd "$(dirname "$0")/.."
DEVICE=${1:-cuda:0}
ITERATIONS=${2:-5}
KSGN=${KSGN:-target/release/ksgn}
FIRST_TOL=1e-4   # relative, first iteration
LATER_TOL=2e-2   # relative, later iterations
[ -x "$KSGN" ] || { echo "[device-check] $KSGN not found: cargo build --release -p ksgn" >&2; exit 1; }

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
say() { printf '[device-check] %s\n' "$*"; }

"$KSGN" synth --preset small --scans 8 --seed 3 --out "$WORK/data" --quiet >/dev/null
"$KSGN" kg --variant external --setting o160r26 --out "$WORK/kg" --quiet >/dev/null

# One config per model with every dropout at 0: the initial weights are drawn on the CPU on any
# device (the engine copies them over), but a GPU draws other dropout masks than the CPU.
for model in sgpn sgfn ksgn; do
    extra=()
    [ "$model" = ksgn ] && extra=(--kg external --knowledge-graph "$WORK/kg/o160r26-external.safetensors")
    "$KSGN" train --model "$model" "${extra[@]}" --preset quick --data "$WORK/data" --seed 1 --threads 1 \
        --iterations "$ITERATIONS" --print-config | sed -E 's/^([a-z_]*dropout) = .*/\1 = 0.0/' > "$WORK/$model.toml"
done

train() { # model device run-dir
    "$KSGN" train --config "$WORK/$1.toml" --device "$2" --out "$3" --quiet >/dev/null
}

# Does libtorch see the device? A refusal here is the answer, not a failure.
if ! probe=$(train sgfn "$DEVICE" "$WORK/probe" 2>&1); then
    if grep -q "no CUDA device\|CUDA device(s)" <<<"$probe"; then
        say "no GPU available here ($(grep -o 'libtorch sees[^;]*' <<<"$probe" | head -1)); nothing compared"
        exit 0
    fi
    printf '%s\n' "$probe" >&2
    exit 1
fi

status=0
for model in sgpn sgfn ksgn; do
    train "$model" cpu "$WORK/$model-cpu"
    train "$model" "$DEVICE" "$WORK/$model-gpu"
    "$KSGN" eval --checkpoint "$WORK/$model-gpu" --split val --device "$DEVICE" --out "$WORK/$model-gpu/eval" >/dev/null
    python3 - "$WORK/$model-cpu/train.jsonl" "$WORK/$model-gpu/train.jsonl" "$model" "$DEVICE" \
        "$FIRST_TOL" "$LATER_TOL" <<'PY' || status=1
import json, sys
cpu, gpu, model, device, first_tol, later_tol = sys.argv[1:]
def losses(path):
    rows = [json.loads(l) for l in open(path)]
    return [(r["iteration"], r["loss"]) for r in rows if "loss" in r]
a, b = losses(cpu), losses(gpu)
if [i for i, _ in a] != [i for i, _ in b] or not a:
    sys.exit(f"[device-check] {model}: the CPU and {device} runs logged different iterations")
worst = 0.0
for k, ((i, x), (_, y)) in enumerate(zip(a, b)):
    rel = abs(x - y) / max(abs(x), 1e-12)
    tol = float(first_tol if k == 0 else later_tol)
    print(f"[device-check] {model} iteration {i}: cpu {x:.6f} {device} {y:.6f} (relative {rel:.2e}, tolerance {tol:g})")
    if rel > tol:
        worst = max(worst, rel)
if worst:
    sys.exit(f"[device-check] {model}: FAILED, losses differ beyond tolerance")
print(f"[device-check] {model}: losses agree")
PY
done
[ "$status" -eq 0 ] && say "all models agree between cpu and $DEVICE" || say "FAILED"
exit "$status"
