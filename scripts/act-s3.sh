#!/usr/bin/env bash
# Evaluates models/act (ACT at models/default's data, schedule and seed;
# models/act/make.sh trains it again, about 2.3 hours) beside models/default,
# as docs/table1.md "ACT at the shipped schedule" reports it: offline on the
# test and val splits of data/default (128 windows) and data/fresh (256;
# recorded and encoded here, not shipped), with the controls and the paired
# differences, at the paper's final cost; and in the loop on the near and
# the unseen generated head suites, paired with `wmnav compare`. About 12
# minutes of datasets on a fresh machine, then about 20 of evaluation on 2
# CPU cores. Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
export WMNAV
scripts/shipped-data.sh
[ -f data/fresh/dataset.json ] || $WMNAV record --seed 7 --scenes 40 --out data/fresh
$WMNAV encode --encoder tiny-dino-head --data data/fresh
$WMNAV encode --encoder tiny-dino-head-4x4 --data data/fresh   # models/default's encoder since 2026-12-24
for split in test val; do
  $WMNAV offline-eval --model models/default --model models/act --data data/default --split $split --windows 128 \
    --controls --goal-cost final --out out/act-$split-default
  $WMNAV offline-eval --model models/default --model models/act --data data/fresh --split $split --windows 256 \
    --controls --goal-cost final --out out/act-$split-fresh
done
for m in default act; do
  $WMNAV eval --suite scenes/suites/near-head.toml --agent wm --model models/$m --jobs 2 --no-pictures --out out/near-head-$m
  $WMNAV eval --suite scenes/suites/near-generated-head.toml --agent wm --model models/$m --jobs 2 --no-pictures --out out/gen-head-$m
done
$WMNAV compare out/near-head-default out/near-head-act
$WMNAV compare out/gen-head-default out/gen-head-act
