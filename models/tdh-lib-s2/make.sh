#!/usr/bin/env bash
# Rebuilds models/tdh-lib-s2 (models/default until 2026-12-17, seventh session) from nothing: record the default dataset, an extra
# dataset of other generated scenes (seed 1) and one of the six library
# scenes (seed 5; its split holds office and campus out), encode all three
# with tiny-dino-head (tiny-dino, models/tiny-dino, under the cost head of
# models/tiny-dino-head), train the cpu-preset Base recipe at twice the cpu
# schedule (6,004 steps), seed 0, one token per frame; write the planner
# settings it was measured with and calibrate its STOP. About 35 minutes on
# 2 CPU cores. Run from the repository root. Figures:
# models/tdh-lib-s2/README.md, docs/table1.md "The library's look in the head's space".
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
$WMNAV record --out data/default
$WMNAV record --seed 1 --scenes 40 --out data/extra
L=$(for f in scenes/library/*.toml; do echo --scene-file $f; done)
$WMNAV record $L --trajectories 100 --seed 5 --out data/library
for d in data/default data/extra data/library; do
  $WMNAV encode --encoder tiny-dino-head --data $d
done
$WMNAV train --preset cpu --data data/default --extra-data data/extra --extra-data data/library \
  --encoder tiny-dino-head --grid 1x1 --seed 0 --recipe base --schedule-scale 2 --out runs/tdh-lib-s2
mkdir -p models/tdh-lib-s2
cp runs/tdh-lib-s2/checkpoint/weights.safetensors runs/tdh-lib-s2/checkpoint/trainer.json models/tdh-lib-s2/
cat > models/tdh-lib-s2/planner.toml <<'TOML'
# The planner settings models/tdh-lib-s2 was measured with (docs/evaluation.md
# "A model's planner settings"; models/tdh-lib-s2/README.md says why): no STOP
# (its calibrated STOP ends library episodes early), the goal cost averaged
# over the horizon's six predictions instead of the last one's alone, and
# every CEM search started from the prior instead of the last plan. The rest
# is the paper's CEM (128 samples x 6 iterations, 4 elites, horizon 6;
# docs/planning.md). `--set` or a suite's [agent.settings] override these.
format = "wmnav-planner/1"

[settings]
stop = false
goal_cost = "mean"
cem = { warm_start = false }
TOML
$WMNAV calibrate-stop --model models/tdh-lib-s2 --data data/default
sha256sum models/tdh-lib-s2/weights.safetensors
