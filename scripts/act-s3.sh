#!/usr/bin/env bash
# ACT at models/default's data, schedule and seed (docs/training.md "ACT at
# the same schedule"): Base + 0.25 x InfoNCE over 7 temporal-permutation
# negatives of each window's own plan (the paper's appendix B.6), 9,006
# steps. Each step rolls out 8 plans, so the run takes about 3.4 hours on 2
# CPU cores, more than one working session: it is resumable, and a
# partial run is kept in checkpoints/s3-actperm (copied into runs/ when no
# run is there yet). Ctrl-C stops it with a checkpoint at the step reached;
# run this script again to go on. When the schedule is done it evaluates
# the model beside models/default: offline on data/default's test split
# (128 windows) and data/fresh's (256), with the controls, and in the loop
# on the near and the unseen generated suites. Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
export WMNAV
scripts/shipped-data.sh
RUN=runs/s3-actperm
if [ ! -f $RUN/checkpoint/trainer.json ] && [ -f checkpoints/s3-actperm/checkpoint/trainer.json ]; then
  mkdir -p runs
  cp -r checkpoints/s3-actperm $RUN
fi
RESUME=""
[ -f $RUN/checkpoint/trainer.json ] && RESUME=--resume
# checkpoints/s3-actperm holds the finished run without its AdamW moments
# (10 MB, not needed to evaluate): nothing is left to train then.
[ -n "$RESUME" ] && [ ! -f $RUN/checkpoint/optimizer.safetensors ] || $WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/extra2 --extra-data data/library \
  --encoder tiny-dino-head --grid 1x1 --seed 0 --schedule-scale 3 --recipe act --act-negatives permutation \
  --out $RUN $RESUME
$WMNAV record --seed 7 --scenes 40 --out data/fresh
$WMNAV encode --encoder tiny-dino-head --data data/fresh
$WMNAV offline-eval --model models/default --model $RUN --data data/default --windows 128 --controls \
  --goal-cost final --out out/offline-s3-act
$WMNAV offline-eval --model models/default --model $RUN --data data/fresh --windows 256 --controls \
  --goal-cost final --out out/fresh-s3-act
for m in default s3-actperm; do
  M=models/default; [ $m = default ] || M=$RUN
  $WMNAV eval --suite scenes/suites/near-head.toml --agent wm --model $M --jobs 2 --no-pictures --out out/near-$m
  $WMNAV eval --suite scenes/suites/near-generated-head.toml --agent wm --model $M --jobs 2 --no-pictures --out out/gen-$m
done
$WMNAV compare out/near-default out/near-s3-actperm
$WMNAV compare out/gen-default out/gen-s3-actperm
