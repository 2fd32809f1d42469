#!/usr/bin/env bash
# Rebuilds models/pose-s2 (the privileged pose-feature world model that was
# models/pose until 2026-12-19, the ceiling of the closed-loop tables then) from scratch on a CPU, from the repository root:
# about 66 minutes on 2 cores.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
[ -d data/default ] || $WMNAV record --out data/default
[ -d data/extra ] || $WMNAV record --seed 1 --scenes 40 --out data/extra
$WMNAV encode --encoder pose --data data/default
$WMNAV encode --encoder pose --data data/extra
$WMNAV train --preset cpu --data data/default --extra-data data/extra --encoder pose --grid 2x2 --seed 0 --recipe base --schedule-scale 2 --out runs/pose-base
mkdir -p models/pose-s2
cp runs/pose-base/checkpoint/weights.safetensors runs/pose-base/checkpoint/trainer.json runs/pose-base/checkpoint/stop.json models/pose-s2/
sha256sum models/pose-s2/weights.safetensors
