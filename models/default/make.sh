#!/usr/bin/env bash
# Rebuilds models/default from nothing: record the default dataset, two
# extra datasets of other generated scenes (seed 1: 40 scenes; seed 2: 100
# scenes) and one of the six library scenes (seed 5; its split holds office
# and campus out), encode all four with tiny-dino-head-4x4 (tiny-dino,
# models/tiny-dino, under the 4 x 4 cost head of models/tiny-dino-head-4x4,
# since 2026-12-24; models/tiny-dino-head-4x4/make.sh remakes that head),
# train the cpu-preset Base recipe at three times the cpu schedule (9,006
# steps), seed 0, one token per frame; write the planner settings it was
# measured with and calibrate its STOP and fit its cost head. About 50
# minutes on 2 CPU cores (32 of them training).
# Run from the repository root. Figures: models/default/README.md,
# docs/table1.md "A finer cost head under tiny-dino" (and, for the recipe,
# "Closing the offline line").
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
WMNAV=$WMNAV scripts/shipped-data.sh
$WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/extra2 --extra-data data/library \
  --encoder tiny-dino-head-4x4 --grid 1x1 --seed 0 --recipe base --schedule-scale 3 --out runs/tdh4-s3
mkdir -p models/default
cp runs/tdh4-s3/checkpoint/weights.safetensors runs/tdh4-s3/checkpoint/trainer.json models/default/
# The planning cost's head: the paper's metric stacked with the one whitened
# by the model's own K-step residuals on data/default's train split.
cargo run --release --example error_whitening -- models/default data/default models/default/whitening.safetensors 0 0.5 1024 train residual 1
cat > models/default/planner.toml <<'TOML'
# The planner settings models/default was measured with (docs/evaluation.md
# "A model's planner settings"; models/default/README.md says why): no STOP
# (its calibrated STOP ends library episodes early), the goal cost averaged
# over the horizon's six predictions instead of the last one's alone, every
# CEM search started from the prior instead of the last plan, and since
# 2026-12-24 the cost read through whitening.safetensors (beside this file):
# the paper's metric stacked with the one whitened by the model's own
# residuals on its training split (examples/error_whitening.rs, MIX 1;
# docs/table1.md "Half the paper's metric, half the whitened one").
# `cost_head = false` restores the paper's cost. Since the twenty-sixth
# session the plan's angular speeds are shrunk toward straight ahead
# (`cem.turn_scale = 0.35`, chosen on the val splits; docs/table1.md
# "Shrinking the planned turns"; 1 restores the paper's plan). The rest is
# the paper's CEM (128 samples x 6 iterations, 4 elites, horizon 6;
# docs/planning.md).
# `--set` or a suite's [agent.settings] override these.
format = "wmnav-planner/1"

[settings]
stop = false
goal_cost = "mean"
cem = { warm_start = false, turn_scale = 0.35 }
cost_head = "whitening.safetensors"
TOML
$WMNAV calibrate-stop --model models/default --data data/default
sha256sum models/default/weights.safetensors models/default/whitening.safetensors
