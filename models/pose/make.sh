#!/usr/bin/env bash
# Rebuilds models/pose (the privileged pose-feature world model, the ceiling
# of the closed-loop tables) from scratch on a CPU, from the repository root:
# the shipped recipe's data and schedule (models/default/make.sh) on the pose
# features at a 2 x 2 grid; about 95 minutes on 2 cores (recording 7 min,
# pose features seconds, training 86.5 min).
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
[ -d data/default ] || $WMNAV record --out data/default
[ -d data/extra ] || $WMNAV record --seed 1 --scenes 40 --out data/extra
[ -d data/extra2 ] || $WMNAV record --seed 2 --scenes 100 --out data/extra2
if [ ! -d data/library ]; then
  L=$(for f in scenes/library/*.toml; do echo --scene-file $f; done)
  $WMNAV record $L --trajectories 100 --seed 5 --out data/library
fi
for d in data/default data/extra data/extra2 data/library; do
  $WMNAV encode --encoder pose --data $d
done
$WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/extra2 --extra-data data/library \
  --encoder pose --grid 2x2 --seed 0 --recipe base --schedule-scale 3 --out runs/pose22-lx2-s3
$WMNAV calibrate-error --model runs/pose22-lx2-s3 --data data/default
mkdir -p models/pose
cp runs/pose22-lx2-s3/checkpoint/{weights.safetensors,trainer.json,stop.json,error.json} models/pose/
sha256sum models/pose/weights.safetensors
