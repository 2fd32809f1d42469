#!/usr/bin/env bash
# Rebuilds models/default from nothing: record the default dataset, encode it
# with random-vit, train the cpu-preset MCR model (Base, then MCR from it),
# seed 0. About 10 minutes on 2 CPU cores. Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
$WMNAV record --out data/default
$WMNAV encode --encoder random-vit --data data/default
$WMNAV train --recipe base --preset cpu --data data/default --encoder random-vit --grid 2x2 --seed 0 --out runs/base
$WMNAV train --recipe mcr --preset cpu --data data/default --encoder random-vit --grid 2x2 --seed 0 --from runs/base --out runs/mcr
mkdir -p models/default
cp runs/mcr/checkpoint/weights.safetensors runs/mcr/checkpoint/trainer.json models/default/
sha256sum models/default/weights.safetensors
