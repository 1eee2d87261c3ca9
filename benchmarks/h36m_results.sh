#!/usr/bin/env bash
# Reproduces docs/RESULTS.md: trains the dmmgan-protocol rows two at a time (one thread each),
# then evaluates every row once on the test split.
#   benchmarks/h36m_results.sh path/to/h36m_17j_50hz.npz [runs]
set -euo pipefail
data=${1:?usage: $0 path/to/h36m_17j_50hz.npz [runs-folder]}
runs=${2:-runs}
dmmgan=.venv/bin/dmmgan
config=benchmarks/configs/h36m-dmmgan.toml

train_pair() {  # variant:out variant:out
    local pids=()
    for spec in "$@"; do
        variant=${spec%%:*}; out=${spec#*:}
        resume=(); [ -f "$runs/$out/last.pt" ] && resume=(--resume)  # continue a killed run
        $dmmgan train --data "$data" --protocol dmmgan --variant "$variant" --config "$config" \
            --out "$runs/$out" "${resume[@]}" > "$runs/$out.log" 2>&1 &
        pids+=($!)
    done
    wait "${pids[@]}"
}
mkdir -p "$runs/results"
train_pair dmmgan:h36m-dmmgan mmgan:h36m-mmgan
train_pair hip-only:h36m-hip-only
for method in zero-velocity constant-velocity; do
    $dmmgan evaluate --method $method --data "$data" --protocol dmmgan --json "$runs/results/$method.json"
done
for name in h36m-dmmgan h36m-mmgan h36m-hip-only; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/$name.json"
done
