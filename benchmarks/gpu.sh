#!/usr/bin/env bash
# The headline DMMGAN row of docs/RESULTS.md (CONFIG, by default
# benchmarks/configs/h36m-dmmgan-v47e-2proc.toml for the 9,900 steps its CPU run reached in its
# 55 minutes in session 45; another CONFIG takes its own step budget) trained on one GPU,
# then evaluated on the test split, as it is and (where its model lacks it) with --hip-mirror on;
# prints the step time, windows a second and the test figures as JSON (benchmarks/train_speed.py).
# NOT YET RUN ON A GPU: written and checked on a CPU-only machine (its CPU twin,
# DEVICE=cpu STEPS=6 benchmarks/gpu.sh synthetic, runs it end to end).
#   benchmarks/gpu.sh path/to/h36m_17j_50hz.npz [runs-folder]
#   PRECISION=bf16 benchmarks/gpu.sh ...   # bfloat16 autocast (fp32 by default)
#   CONFIG=benchmarks/configs/OTHER.toml STEPS=N benchmarks/gpu.sh ...
set -euo pipefail
data=${1:?usage: $0 path/to/h36m_17j_50hz.npz [runs-folder]}
runs=${2:-runs}
device=${DEVICE:-cuda}
precision=${PRECISION:-fp32}
row=benchmarks/configs/h36m-dmmgan-v47e-2proc.toml
config=${CONFIG:-$row}
[ "$config" = "$row" ] && STEPS=${STEPS:-9900}  # the steps of the row's 55 CPU minutes
python=${PYTHON:-.venv/bin/python}
out="$runs/gpu-$(basename "$config" .toml)-$device-$precision"
mkdir -p "$runs"

# --minutes 0 lifts the CPU run's 60-minute limit: the budget is the config's steps (or STEPS).
options=(--protocol dmmgan --config "$config")
[ -n "${STEPS:-}" ] && options+=(--steps "$STEPS")
[ -f "$out/last.pt" ] && options=(--resume)  # continue a killed run
"$python" -m dmmgan train --data "$data" "${options[@]}" --out "$out" --minutes 0 \
    --device "$device" --precision "$precision" > "$out.log" 2>&1
"$python" -m dmmgan evaluate --checkpoint "$out/best.pt" --data "$data" --device "$device" \
    --precision "$precision" --json "$out/test.json" > "$out-evaluate.log" 2>&1
# Once more with each hip trajectory averaged with its mirror image's (prediction only; chosen
# on S8 held out in session 41, docs/MODEL.md): the figures beside the model's own. A config
# whose model has it already (the row, v47e) needs no second evaluation.
mirror=()
if ! grep -q '^hip_mirror = true' "$config"; then
    "$python" -m dmmgan evaluate --checkpoint "$out/best.pt" --data "$data" --device "$device" \
        --precision "$precision" --hip-mirror on --json "$out/test-hip-mirror.json" \
        > "$out-evaluate-hip-mirror.log" 2>&1
    mirror=(--hip-mirror-report "$out/test-hip-mirror.json")
fi
"$python" benchmarks/train_speed.py "$out" --report "$out/test.json" "${mirror[@]}" \
    --device "$device"
