#!/usr/bin/env bash
# Rebuilds models/head: the shipped cpu-preset Base run (seed 0) on the
# tiny-dino-head encoder (tiny-dino under models/tiny-dino-head's cost head;
# images only), one token per frame (grid 1 x 1). About 30 minutes on 2 CPU
# cores once data/default and data/extra exist with their tiny-dino caches
# (models/default/make.sh). Run from the repository root. Figures:
# models/head/README.md, docs/table1.md "A predictor in the cost head's space".
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
for d in data/default data/extra; do
  $WMNAV encode --encoder tiny-dino-head --data $d   # or, from the tiny-dino cache: cargo run --release --example head_cache -- models/tiny-dino-head/head.safetensors $d
done
$WMNAV train --preset cpu --data data/default --extra-data data/extra --encoder tiny-dino-head --grid 1x1 --seed 0 --recipe base --out runs/tdh-base
mkdir -p models/head
cp runs/tdh-base/checkpoint/weights.safetensors runs/tdh-base/checkpoint/trainer.json models/head/
$WMNAV calibrate-stop --model models/head --data data/default
sha256sum models/head/weights.safetensors
