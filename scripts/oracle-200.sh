#!/usr/bin/env bash
# The oracle on every sampled short episode of 200 generated scenes (seeds
# 6000-6099, indoor and outdoor; docs/scene-format.md). Run from the
# repository root: scripts/oracle-200.sh [OUT] (default out/oracle-200).
# About 4 minutes on 2 cores.
set -euo pipefail
WMNAV=${WMNAV:-target/release/wmnav}
[ -x "$WMNAV" ] || cargo build --release
D=${1:-out/oracle-200}
rm -rf "$D"
mkdir -p "$D/scenes"
printf 'format = "wmnav-suite/1"\nname = "sampled-200"\nseeds = [0]\n\n[agent]\nname = "oracle"\n' > "$D/suite.toml"
for s in $(seq 6000 6099); do
  for k in indoor outdoor; do
    "$WMNAV" scene gen --kind $k --seed $s --near 0 -o "$D/scenes/$k-$s.toml" | sed "s/^/$k-$s: /" >> "$D/gen.log"
    printf '\n[[scenes]]\nfile = "scenes/%s-%s.toml"\ntiers = ["short"]\n' $k $s >> "$D/suite.toml"
  done
done
grep -c replaced "$D/gen.log" | sed 's/^/scenes with replaced candidates: /' || true
"$WMNAV" eval --suite "$D/suite.toml" --no-pictures --jobs 1 --out "$D/eval"
