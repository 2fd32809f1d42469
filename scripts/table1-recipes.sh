#!/usr/bin/env bash
# Trains every recipe of the paper's Table 1 at models/default's data, seed
# and encoder beside models/default's own run, and evaluates them offline on
# the test splits of data/default (128 windows) and data/fresh (256) with
# the controls and paired differences, at the paper's final cost, as
# docs/table1.md "Every recipe on tiny-dino-head-4x4" reports them: TF,
# TF + MCR, DINO-WM and Base + MCR at three times the cpu schedule
# (models/default's); ACT (the paper's permutation negatives), which costs
# seven extra rollouts a step, and ACT + MCR at the cpu schedule, beside a
# Base at the same schedule. BASE is models/default's training run
# (models/default/make.sh writes runs/tdh4-s3). About 100 minutes of
# training (49 of them ACT) and 13 of offline evaluation on 2 CPU cores;
# LOOP=1 adds the near and the unseen generated head suites (5-15
# minutes a model, the longer for models that reach fewer goals). ACT3=1
# then trains ACT and ACT + MCR at three times the cpu schedule too (about
# 2.3 hours alone; the twenty-seventh session's rows) and scores them
# beside BASE and the 1x ACT in $O-act3-test-*. A finished run or report
# is kept, so a stopped script resumes where it stopped. Run from the
# repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
ENC=${ENC:-tiny-dino-head-4x4}
BASE=${BASE:-runs/tdh4-s3}
P=${P:-runs/t4}
O=${O:-out/t4}
[ -f "$BASE/checkpoint/weights.safetensors" ] || { echo "no $BASE: run models/default/make.sh first (it trains $BASE)" >&2; exit 2; }
[ -f data/fresh/dataset.json ] || $WMNAV record --seed 7 --scenes 40 --out data/fresh
[ -d data/fresh/features/$ENC ] || $WMNAV encode --encoder $ENC --data data/fresh
T="$WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/extra2 --extra-data data/library --encoder $ENC --grid 1x1 --seed 0"
# A run is finished when train wrote its marker after the last step; one
# stopped before it resumes from its last checkpoint (--from is then unused).
train() {
  local out=$1; shift
  [ -f $out/done ] && return 0
  if [ -f $out/checkpoint/trainer.json ]; then $T "$@" --out $out --resume; else rm -rf $out; $T "$@" --out $out; fi
  touch $out/done
}
train $P-mcr --schedule-scale 3 --recipe mcr --from $BASE
train $P-tf --schedule-scale 3 --recipe tf
train $P-tf+mcr --schedule-scale 3 --recipe tf+mcr --from $P-tf
train $P-dinowm --schedule-scale 3 --recipe dinowm
train $P-base-1x --schedule-scale 1 --recipe base
train $P-act-1x --schedule-scale 1 --recipe act --act-negatives permutation
train $P-act-1x+mcr --schedule-scale 1 --recipe act+mcr --act-negatives permutation --from $P-act-1x
RUNS="$BASE $P-mcr $P-tf $P-tf+mcr $P-dinowm $P-base-1x $P-act-1x $P-act-1x+mcr"
models() { for m in "$@"; do printf -- '--model %s ' $m; done; }
M=$(models $RUNS)
[ -f $O-test-default/offline.json ] || $WMNAV offline-eval $M --data data/default --windows 128 --controls --goal-cost final --out $O-test-default
[ -f $O-test-fresh/offline.json ] || $WMNAV offline-eval $M --data data/fresh --windows 256 --controls --goal-cost final --out $O-test-fresh
if [ "${LOOP:-0}" = 1 ]; then
  for m in $RUNS; do
    n=$(basename $m)
    [ -f $O-near-$n/report.json ] || $WMNAV eval --suite scenes/suites/near-head.toml --agent wm --model $m --jobs 2 --no-pictures --out $O-near-$n
    [ -f $O-gen-$n/report.json ] || $WMNAV eval --suite scenes/suites/near-generated-head.toml --agent wm --model $m --jobs 2 --no-pictures --out $O-gen-$n
  done
fi
if [ "${ACT3:-0}" = 1 ]; then
  train $P-act --schedule-scale 3 --recipe act --act-negatives permutation
  train $P-act+mcr --schedule-scale 3 --recipe act+mcr --act-negatives permutation --from $P-act
  M3=$(models $BASE $P-act-1x $P-act $P-act+mcr)
  [ -f $O-act3-test-default/offline.json ] || $WMNAV offline-eval $M3 --data data/default --windows 128 --controls --goal-cost final --out $O-act3-test-default
  [ -f $O-act3-test-fresh/offline.json ] || $WMNAV offline-eval $M3 --data data/fresh --windows 256 --controls --goal-cost final --out $O-act3-test-fresh
fi
