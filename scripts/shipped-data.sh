#!/usr/bin/env bash
# The four datasets models/default is trained on, with their tiny-dino,
# tiny-dino-head and tiny-dino-head-4x4 feature caches (the two head caches
# made from the tiny-dino one by examples/head_cache.rs, bit-identical to
# `wmnav encode` with those encoders): the default dataset, two extra datasets of other generated
# scenes (seed 1: 40 scenes; seed 2: 100 scenes) and one of the six library
# scenes (seed 5; its split holds office and campus out). Trajectories and
# features already there are kept (`wmnav record` and `wmnav encode` go on
# where they stopped). About 17 minutes on 2 CPU cores (7.5 of them
# recording). Run from the repository root; used by models/default/make.sh
# and scripts/act-s3.sh.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
$WMNAV record --out data/default
$WMNAV record --seed 1 --scenes 40 --out data/extra
$WMNAV record --seed 2 --scenes 100 --out data/extra2
L=$(for f in scenes/library/*.toml; do echo --scene-file $f; done)
$WMNAV record $L --trajectories 100 --seed 5 --out data/library
D="data/default data/extra data/extra2 data/library"
for d in $D; do
  $WMNAV encode --encoder tiny-dino --data $d
done
cargo run --release --example head_cache -- models/tiny-dino-head/head.safetensors $D
cargo run --release --example head_cache -- --encoder tiny-dino-head-4x4 models/tiny-dino-head-4x4/head.safetensors $D
