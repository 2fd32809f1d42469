#!/usr/bin/env bash
# Rebuilds models/tiny-dino from nothing: record the default dataset (if
# absent) and train the tiny-dino encoder by DINO self-distillation on its
# training split, seed 0, with the shipped defaults (DinoConfig::tiny()).
# About an hour on 2 CPU cores. Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
[ -f data/default/dataset.json ] || $WMNAV record --out data/default
$WMNAV pretrain-encoder --data data/default --out runs/tiny-dino --seed 0 --checkpoint-every 250
mkdir -p models/tiny-dino
cp runs/tiny-dino/weights.safetensors runs/tiny-dino/encoder.json models/tiny-dino/
sha256sum models/tiny-dino/weights.safetensors
