#!/usr/bin/env bash
# Rebuilds models/td-mcr (models/default until 2026-12-17) from nothing: record the default dataset and an
# extra training dataset of other scenes (seed 1), encode both with
# tiny-dino (models/tiny-dino), train the cpu-preset Base run and the MCR
# phase from it, seed 0. About 30 minutes on 2 CPU cores. Run from the
# repository root. Figures: models/td-mcr/README.md, docs/training.md.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
$WMNAV record --out data/default
$WMNAV record --seed 1 --scenes 40 --out data/extra
$WMNAV encode --encoder tiny-dino --data data/default
$WMNAV encode --encoder tiny-dino --data data/extra
T="$WMNAV train --preset cpu --data data/default --extra-data data/extra --encoder tiny-dino --grid 2x2 --seed 0"
$T --recipe base --out runs/td-base
$T --recipe mcr --from runs/td-base --out runs/td-mcr
mkdir -p models/td-mcr
cp runs/td-mcr/checkpoint/weights.safetensors runs/td-mcr/checkpoint/trainer.json models/td-mcr/
$WMNAV calibrate-stop --model models/td-mcr --data data/default
sha256sum models/td-mcr/weights.safetensors
