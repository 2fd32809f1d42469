#!/usr/bin/env bash
# Rebuilds models/reach-vit: record the default dataset and the extra
# training dataset (if absent), then fine-tune the shipped tiny-dino so the
# planning cost on its features follows the distance between the recorded
# poses (wmnav train-reach-encoder, seed 0, the shipped defaults: 1,000
# steps, peak lr 5e-4). About 13 minutes on 2 CPU cores. Run from the
# repository root. Figures: models/reach-vit/README.md, docs/encoders.md.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
[ -f data/default/dataset.json ] || $WMNAV record --out data/default
[ -f data/extra/dataset.json ] || $WMNAV record --seed 1 --scenes 40 --out data/extra
$WMNAV train-reach-encoder --data data/default --extra-data data/extra \
    --init models/tiny-dino/weights.safetensors --out runs/reach-vit --seed 0 --steps 1000 --lr 5e-4
mkdir -p models/reach-vit
cp runs/reach-vit/weights.safetensors runs/reach-vit/encoder.json models/reach-vit/
sha256sum models/reach-vit/weights.safetensors
