#!/usr/bin/env bash
# Rebuilds models/tiny-dino-head/head.safetensors: the learned cost head on
# tiny-dino's 2 x 2 cells (examples/cost_head.rs), trained on the tiny-dino
# caches of data/default's train split and data/extra (named on the command
# line; the example reads no other dataset), 6,000 steps at 3e-3. About 5 minutes on 2 CPU cores after the
# caches exist (models/default/make.sh makes them). Run from the repository root.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
[ -d data/default/features/tiny-dino ] || $WMNAV encode --encoder tiny-dino --data data/default
[ -d data/extra/features/tiny-dino ] || $WMNAV encode --encoder tiny-dino --data data/extra
cargo run --release --example cost_head -- models/tiny-dino-head/head.safetensors 6000 3e-3 data/default:train data/extra
sha256sum models/tiny-dino-head/head.safetensors
