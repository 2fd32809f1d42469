#!/usr/bin/env bash
# Rebuilds models/act from nothing: the datasets models/default trains on
# (scripts/shipped-data.sh), then the paper's ACT recipe (Base + 0.25 x
# InfoNCE over 7 temporal-permutation negatives of each window's own plan,
# appendix B.6) at models/default's schedule, data, encoder and seed. Each
# step rolls out 8 plans, so the 9,006 steps take about 2.3 hours alone on
# 2 CPU cores (138.6 min on 2026-12-22); Ctrl-C stops it with a checkpoint
# and running this script again resumes it. Run from the repository root.
# Figures: models/act/README.md, docs/table1.md "ACT at the shipped schedule".
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
WMNAV=$WMNAV scripts/shipped-data.sh
RUN=runs/s3-actperm
RESUME=""
[ -f $RUN/checkpoint/trainer.json ] && RESUME=--resume
$WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/extra2 --extra-data data/library \
  --encoder tiny-dino-head --grid 1x1 --seed 0 --schedule-scale 3 --recipe act --act-negatives permutation \
  --out $RUN $RESUME
mkdir -p models/act
cp $RUN/checkpoint/weights.safetensors $RUN/checkpoint/trainer.json $RUN/checkpoint/stop.json models/act/
sha256sum models/act/weights.safetensors
