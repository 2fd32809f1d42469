#!/usr/bin/env bash
# Rebuilds models/tiny-dino-head-4x4/head.safetensors: the learned cost head
# on tiny-dino's 4 x 4 cells (examples/cost_head.rs, COST_HEAD_GRID=4),
# trained on the tiny-dino caches of data/default's train split, data/extra,
# data/extra2 and data/library's train split (the four datasets
# models/default is trained on; scripts/shipped-data.sh records them),
# 6,000 steps at 3e-3, seed 0, then rescaled so that its features have the
# RMS of models/tiny-dino-head's on the same frames (1.553). About 11
# minutes on 2 CPU cores after the caches exist. Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
for d in default extra extra2 library; do
  [ -d data/$d/features/tiny-dino ] || $WMNAV encode --encoder tiny-dino --data data/$d
done
COST_HEAD_GRID=4 COST_HEAD_RMS=1.553 cargo run --release --example cost_head -- \
  models/tiny-dino-head-4x4/head.safetensors 6000 3e-3 data/default:train data/extra data/extra2 data/library:train
sha256sum models/tiny-dino-head-4x4/head.safetensors
