#!/usr/bin/env bash
# Reproduces docs/RESULTS.md: trains its rows two at a time (one thread each, as measured) or
# one at a time on both cores (`--nproc 2`), then evaluates every row once on the test split.
# The rows of sessions 45, 31, 29, 27, 25, 17, 16, 15, 14, 13, 12, 11, 10, 9, 8, 7, 6, 5, 3 and 4 come first, in that order; the rows of sessions 1 and 2
# were measured with the code of commit abd005c, whose defaults differ (check it out to
# reproduce them exactly).
#   benchmarks/h36m_results.sh path/to/h36m_17j_50hz.npz [runs-folder]
set -euo pipefail
data=${1:?usage: $0 path/to/h36m_17j_50hz.npz [runs-folder]}
runs=${2:-runs}
dmmgan=.venv/bin/dmmgan
python=.venv/bin/python
configs=benchmarks/configs

train_together() {  # protocol:variant:config:out ... (variant "-": the config's method)
    local pids=()
    for spec in "$@"; do
        IFS=: read -r protocol variant config out <<< "$spec"
        resume=(--protocol "$protocol" --config "$configs/$config.toml")
        [ "$variant" != - ] && resume+=(--variant "$variant")
        [ -f "$runs/$out/last.pt" ] && resume=(--resume)  # continue a killed run
        $dmmgan train --data "$data" "${resume[@]}" --out "$runs/$out" > "$runs/$out.log" 2>&1 &
        pids+=($!)
    done
    wait "${pids[@]}"
}

train_both() {  # protocol config out: one run, two gloo processes of one thread each
    local resume=(--protocol "$1" --config "$configs/$2.toml")
    [ -f "$runs/$3/last.pt" ] && resume=(--resume)  # continue a killed run (same --nproc)
    $dmmgan train --nproc 2 --data "$data" "${resume[@]}" --out "$runs/$3" > "$runs/$3.log" 2>&1
}

row_reports() {  # session out [val-fraction]: validation realism and groups; test, once, with
    # groups and the hip module fed the true pose (docs/RESULTS.md). With a val-fraction, a run
    # that held nothing out ([split] val_fraction = 0): realism on the tails it trained on
    local best="$runs/$2/best.pt" tails=() splits="val test"
    [ -n "${3:-}" ] && tails=(--val-fraction "$3") && splits=test
    $python benchmarks/validate_realism.py --data "$data" "${tails[@]}" "$best" > "$runs/results/$1-$2-val.json"
    for split in $splits; do
        $python benchmarks/sample_groups.py --data "$data" --explorers 4 --split $split "$best" \
            > "$runs/results/$1-$2-groups-$split.json"
    done
    $dmmgan evaluate --checkpoint "$best" --data "$data" --json "$runs/results/$1-$2.json"
    $python benchmarks/hip_given_pose.py --data "$data" --split test "$best" > "$runs/results/$1-$2-hip-given-pose-test.json"
}

mkdir -p "$runs/results"
# Session 45 (issue 9): v47a's recipe (batch 32, the similarity loss at half weight, no
# dropout, hip_mirror) with the floor prior at 200, every training frame, 55 minutes (v47e,
# the row; session 45 trained it as runs/h36m-dmmgan-v47e-2proc-run3).
train_both dmmgan h36m-dmmgan-v47e-2proc h36m-dmmgan-v47e-2proc
row_reports s45 h36m-dmmgan-v47e-2proc 0.1
# Session 31 (issue 9): v35a's recipe on every frame of the training subjects, nothing held
# out for validation, for 55 minutes (v39a, the row of sessions 31 to 44).
train_both dmmgan h36m-dmmgan-v39a-2proc h36m-dmmgan-v39a-2proc
row_reports s31 h36m-dmmgan-v39a-2proc 0.1
# Session 29 (issue 9): v33a's recipe with the generators' learning rate at 2e-3, for 55
# minutes (v35a, the row of sessions 29 and 30).
train_both dmmgan h36m-dmmgan-v35a-2proc h36m-dmmgan-v35a-2proc
row_reports s29 h36m-dmmgan-v35a-2proc
# Session 27 (issue 9): v30a's recipe with the critic at a quarter of its weight, for 55
# minutes (v33a, session 27's row).
train_both dmmgan h36m-dmmgan-v33a-2proc h36m-dmmgan-v33a-2proc
row_reports s27 h36m-dmmgan-v33a-2proc
# Session 25 (issue 9): v29a's recipe for 58 minutes, best.pt chosen only among the steps with
# no sample implausible in more than 5% of the validation windows (v30a, the row of session 25;
# 59 minutes).
train_both dmmgan h36m-dmmgan-v30a-2proc h36m-dmmgan-v30a-2proc
row_reports s25 h36m-dmmgan-v30a-2proc
# Session 17 (issue 9): the row's config with 32 multimodal futures (v18a, the row of sessions
# 17 to 24; 55 minutes).
train_both dmmgan h36m-dmmgan-v18a-2proc h36m-dmmgan-v18a-2proc
row_reports s17 h36m-dmmgan-v18a-2proc
# Session 16 (issue 9): v15a's config at the row's 6,000 steps (v16a, the row of session 16; 80
# minutes on that day's machine). Session 17 ran it again on a fresh, faster machine (51
# minutes, its reports as s17-*): a second run of the same config.
train_both dmmgan h36m-dmmgan-v16a-2proc h36m-dmmgan-v16a-2proc
row_reports s16 h36m-dmmgan-v16a-2proc
# Session 15 (issue 9): the row with mirror augmentation (v14b; its 6,000 steps took 91 minutes
# on that day's machine: 85, then --resume --minutes 100 for the rest) and with 16 multimodal
# futures in 3,000 steps (v15a); validation realism and groups of both; the row's trajectory
# with its hip module fed the true pose, on validation and test.
$dmmgan train --nproc 2 --data "$data" --config $configs/h36m-dmmgan-v14b-2proc.toml --minutes 100 \
    --out "$runs/h36m-dmmgan-v14b-2proc" > "$runs/h36m-dmmgan-v14b-2proc.log" 2>&1
train_both dmmgan h36m-dmmgan-v15a-2proc h36m-dmmgan-v15a-2proc
$python benchmarks/validate_realism.py --data "$data" "$runs"/h36m-dmmgan-v1[45]?-2proc/best.pt > "$runs/results/s15-val.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 4 "$runs"/h36m-dmmgan-v14b-2proc/best.pt \
    "$runs"/h36m-dmmgan-v15a-2proc/best.pt > "$runs/results/s15-groups-val.json"
for split in val test; do
    $python benchmarks/hip_given_pose.py --data "$data" --split $split "$runs/h36m-dmmgan-v14a-2proc/best.pt" \
        > "$runs/results/s15-hip-given-pose-$split.json"
done
# Session 14 (issue 9): the row with 6 likely samples and 4 explorers (v14a, the row; it
# trained with --minutes 85 on a day the machine ran 1.3 times slower, for its 6,000 steps);
# validation realism and groups (each sample's worth: best-of-N without it) of v13a and v14a;
# test, once, of v14a.
$dmmgan train --nproc 2 --data "$data" --config $configs/h36m-dmmgan-v14a-2proc.toml --minutes 85 \
    --out "$runs/h36m-dmmgan-v14a-2proc" > "$runs/h36m-dmmgan-v14a-2proc.log" 2>&1
$python benchmarks/validate_realism.py --data "$data" "$runs/h36m-dmmgan-v14a-2proc/best.pt" > "$runs/results/s14-val.json"
$python benchmarks/sample_groups.py --data "$data" "$runs/h36m-dmmgan-v13a-2proc/best.pt" > "$runs/results/s14-groups-v13a.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 4 "$runs/h36m-dmmgan-v14a-2proc/best.pt" > "$runs/results/s14-groups-v14a.json"
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v14a-2proc/best.pt" --data "$data" --json "$runs/results/s14-h36m-dmmgan-v14a-2proc.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 4 --split test "$runs/h36m-dmmgan-v14a-2proc/best.pt" > "$runs/results/s14-groups-test.json"
# Session 13 (issue 9): v12b at a cheaper critic update (v13a, the row), and the same with the
# critic's samples drawn from the explorers (v13b); the step time of the rows; validation
# realism and groups; test, once, of the chosen one.
for name in h36m-dmmgan-v13a-2proc h36m-dmmgan-v13b-2proc; do
    train_both dmmgan $name $name
done
$python benchmarks/step_profile.py --data "$data" --batch-size 32 --repeats 9 \
    --config $configs/h36m-dmmgan-v11a-2proc.toml --config $configs/h36m-dmmgan-v12b-2proc.toml \
    --config $configs/h36m-dmmgan-v13a-2proc.toml > "$runs/results/s13-step-profile.json"
$python benchmarks/validate_realism.py --data "$data" "$runs"/h36m-dmmgan-v13[ab]-2proc/best.pt > "$runs/results/s13-val.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 5 "$runs"/h36m-dmmgan-v13[ab]-2proc/best.pt > "$runs/results/s13-groups-val.json"
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v13a-2proc/best.pt" --data "$data" --json "$runs/results/s13-h36m-dmmgan-v13a-2proc.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 5 --split test "$runs"/h36m-dmmgan-v13a-2proc/best.pt > "$runs/results/s13-groups-test.json"
# Session 12 (issues 9 and 13): session 11's explorer pull with the explorers' threshold at
# 0.45 m (v12a), and the row with the critic and the floor prior on 3 samples (v12b);
# validation realism and groups of both; the row's speed beside the code before it is
# benchmarks/latency.py --baseline OLD/src (docs/RESULTS.md).
for name in h36m-dmmgan-v12a-2proc h36m-dmmgan-v12b-2proc; do
    train_both dmmgan $name $name
done
$python benchmarks/validate_realism.py --data "$data" "$runs"/h36m-dmmgan-v12[ab]-2proc/best.pt > "$runs/results/s12-val.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 5 "$runs"/h36m-dmmgan-v12[ab]-2proc/best.pt > "$runs/results/s12-groups-val.json"
# Session 11 (issues 9 and 13): the row with a hip GRU of width 64 on the issue's whole
# 60 minutes (v11a), and the same with every explorer pulled to its nearest pseudo future
# (v11c); validation realism and groups of both; test, once, of the chosen one.
for name in h36m-dmmgan-v11a-2proc h36m-dmmgan-v11c-2proc; do
    train_both dmmgan $name $name
done
$python benchmarks/validate_realism.py --data "$data" "$runs"/h36m-dmmgan-v11[ac]-2proc/best.pt > "$runs/results/s11-val.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 5 "$runs"/h36m-dmmgan-v11[ac]-2proc/best.pt > "$runs/results/s11-groups-val.json"
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v11a-2proc/best.pt" --data "$data" --json "$runs/results/s11-h36m-dmmgan-v11a-2proc.json"
$python benchmarks/sample_groups.py --data "$data" --explorers 5 --split test "$runs"/h36m-dmmgan-v11a-2proc/best.pt > "$runs/results/s11-groups-test.json"
# Session 10 (issue 9): which way the person faces. Arms A (session 9's row), B (+ rotation
# augmentation) and C (heading = "facing") with subject S8 held out for validation; the chosen
# arm on all five subjects (v10d, the row); the figures of each in a world turned about the
# vertical (benchmarks/heading.py), on validation for the arms and on test for the rows.
for name in h36m-dmmgan-v10a-2proc h36m-dmmgan-v10b-2proc h36m-dmmgan-v10c-2proc h36m-dmmgan-v10d-2proc; do
    train_both dmmgan $name $name
done
$python benchmarks/validate_realism.py --data "$data" "$runs"/h36m-dmmgan-v10[abcd]-2proc/best.pt > "$runs/results/s10-val.json"
$python benchmarks/heading.py --data "$data" "$runs"/h36m-dmmgan-v10[abc]-2proc/best.pt > "$runs/results/s10-heading-val.json"
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v10d-2proc/best.pt" --data "$data" --json "$runs/results/s10-h36m-dmmgan-v10d-2proc.json"
$python benchmarks/heading.py --data "$data" --split test "$runs"/h36m-dmmgan-v9d-2proc/best.pt \
    "$runs"/h36m-dmmgan-v10d-2proc/best.pt > "$runs/results/s10-heading-test.json"
# Session 9 (issues 9 and 13): multimodal pseudo futures matched to the explorers (v9a), to
# both their nearest sample and their nearest explorer (v9b), with the pose prior at 32
# (v9c), and with generators of width 64 (v9d).
for name in h36m-dmmgan-v9a-2proc h36m-dmmgan-v9b-2proc h36m-dmmgan-v9c-2proc h36m-dmmgan-v9d-2proc; do
    train_both dmmgan $name $name
done
for name in h36m-dmmgan-v9c-2proc h36m-dmmgan-v9d-2proc; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/s9-$name.json"
done
# Session 8 (issue 9): distinct multimodal matches (stopped after step 1,000 in session 8;
# validation only), likely samples and explorers at 0.3 and 0.4 m, then with separate
# generators (the row), then with the floor prior.
train_both dmmgan h36m-ab-distinct-multimodal h36m-ab-distinct-multimodal
for name in h36m-dmmgan-v8-2proc h36m-dmmgan-v8b-2proc h36m-dmmgan-v8c-2proc h36m-dmmgan-v8d-2proc; do
    train_both dmmgan $name $name
done
for name in h36m-dmmgan-v8c-2proc h36m-dmmgan-v8d-2proc; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/s8-$name.json"
done
# Session 7: the 10 FPS DMMGAN for the dlow protocol at epsilon 0.15 on both cores, for the
# issue's 90 minutes less evaluation.
train_both dlow-10fps h36m-dlow10-dmmgan-s7 h36m-dlow10-dmmgan-s7
$dmmgan evaluate --checkpoint "$runs/h36m-dlow10-dmmgan-s7/best.pt" --data "$data" --protocol dlow \
    --json "$runs/results/dlow-h36m-dlow10-dmmgan-s7.json"
# Session 7 (issue 9): separate generators, with the paper's M-step schedule (validation only)
# and with the similarity loss throughout.
train_both dmmgan h36m-ab-bank-schedule h36m-ab-bank-schedule
train_both dmmgan h36m-dmmgan-v7-2proc h36m-dmmgan-v7-2proc
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v7-2proc/best.pt" --data "$data" \
    --json "$runs/results/h36m-dmmgan-v7-2proc.json"
# Session 6: the default DMMGAN on both cores for the headline's whole 60 minutes, then the
# 10 FPS DMMGAN for the dlow protocol on both cores.
train_both dmmgan h36m-dmmgan-v6-2proc h36m-dmmgan-v6-2proc
$dmmgan evaluate --checkpoint "$runs/h36m-dmmgan-v6-2proc/best.pt" --data "$data" \
    --json "$runs/results/h36m-dmmgan-v6-2proc.json"
train_both dlow-10fps h36m-dlow10-dmmgan-2proc h36m-dlow10-dmmgan-2proc
$dmmgan evaluate --checkpoint "$runs/h36m-dlow10-dmmgan-2proc/best.pt" --data "$data" --protocol dlow \
    --json "$runs/results/dlow-h36m-dlow10-dmmgan-2proc.json"
# Session 5: the default DMMGAN (onset prior) beside the 10 FPS DMMGAN with the whole-sequence
# similarity for the dlow protocol; then the whole-sequence option under the dmmgan protocol.
train_together dmmgan:-:h36m-dmmgan-v5:h36m-dmmgan-v5 dlow-10fps:-:h36m-dlow10-dmmgan-sequence:h36m-dlow10-dmmgan-sequence
train_together dmmgan:-:h36m-ab-sequence-ramp:h36m-dmmgan-sequence
train_both dmmgan h36m-dmmgan-v5-2proc h36m-dmmgan-v5-2proc
for name in h36m-dmmgan-v5 h36m-dmmgan-sequence h36m-dmmgan-v5-2proc; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/$name.json"
done
$dmmgan evaluate --checkpoint "$runs/h36m-dlow10-dmmgan-sequence/best.pt" --data "$data" --protocol dlow \
    --json "$runs/results/dlow-h36m-dlow10-dmmgan-sequence.json"
# Session 3: the headline DMMGAN and its MMGAN ablation, then the two retrained baselines.
train_together dmmgan:-:h36m-dmmgan-v3:h36m-dmmgan-v3 dmmgan:-:h36m-mmgan-v3:h36m-mmgan-v3
train_together dmmgan:-:h36m-dlow-adapted:h36m-dlow-adapted dmmgan:-:h36m-stpotr:h36m-stpotr
for name in h36m-dmmgan-v3 h36m-mmgan-v3 h36m-dlow-adapted h36m-stpotr; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/$name.json"
done
for method in zero-velocity constant-velocity; do
    $dmmgan evaluate --method $method --data "$data" --protocol dmmgan --json "$runs/results/dmmgan-$method.json"
done
# Session 4: the dlow protocol through 10 FPS models, and the pose-only DLow beside them.
train_together dlow-10fps:-:h36m-dlow10-mmgan:h36m-dlow10-mmgan dlow-10fps:-:h36m-dlow10-dmmgan:h36m-dlow10-dmmgan
train_together dlow:-:h36m-dlow-protocol-dlow-pose:h36m-dlow-protocol-dlow-pose
for name in h36m-dlow10-mmgan h36m-dlow10-dmmgan h36m-dlow-protocol-dlow-pose; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --protocol dlow --json "$runs/results/dlow-$name.json"
done
for method in zero-velocity constant-velocity; do
    $dmmgan evaluate --method $method --data "$data" --protocol dlow --json "$runs/results/dlow-$method.json"
done
[ "${SESSION3_ONLY:-0}" = 1 ] && exit 0
train_together dmmgan:dmmgan:h36m-dmmgan-always:h36m-dmmgan dmmgan:mmgan:h36m-dmmgan:h36m-mmgan
train_together dmmgan:dmmgan:h36m-dmmgan:h36m-dmmgan-m60 dmmgan:hip-only:h36m-hip-only:h36m-hip-only
train_together dlow:dmmgan:h36m-dlow:h36m-dlow-dmmgan
# Twice the DMMGAN budget: the 3,000-step run continued to 6,000 steps (session 2).
[ -d "$runs/h36m-dmmgan-long" ] || cp -r "$runs/h36m-dmmgan" "$runs/h36m-dmmgan-long"
$dmmgan train --data "$data" --out "$runs/h36m-dmmgan-long" --resume --steps 6000 --minutes 66 \
    > "$runs/h36m-dmmgan-long.log" 2>&1
# Rotation augmentation, both variants (session 2).
train_together dmmgan:dmmgan:h36m-dmmgan-rotation:h36m-dmmgan-rotation dmmgan:mmgan:h36m-dmmgan-rotation:h36m-mmgan-rotation
# The paper's baselines (session 2).
train_together dmmgan:-:h36m-dlow-adapted:h36m-dlow-adapted dmmgan:-:h36m-stpotr:h36m-stpotr
train_together dmmgan:-:h36m-dlow-pose:h36m-dlow-pose
train_together dlow:-:h36m-dlow-protocol-dlow:h36m-dlow-protocol-dlow dlow:-:h36m-dlow-protocol-dlow-pose:h36m-dlow-protocol-dlow-pose
for protocol in dmmgan dlow; do
    for method in zero-velocity constant-velocity; do
        $dmmgan evaluate --method $method --data "$data" --protocol $protocol --json "$runs/results/$protocol-$method.json"
    done
done
for name in h36m-dmmgan h36m-dmmgan-long h36m-dmmgan-m60 h36m-mmgan h36m-hip-only h36m-dlow-dmmgan \
        h36m-dmmgan-rotation h36m-mmgan-rotation \
        h36m-dlow-adapted h36m-stpotr h36m-dlow-pose h36m-dlow-protocol-dlow h36m-dlow-protocol-dlow-pose; do
    $dmmgan evaluate --checkpoint "$runs/$name/best.pt" --data "$data" --json "$runs/results/$name.json"
done
