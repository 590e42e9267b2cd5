#!/usr/bin/env bash
# Installs what is missing, builds bmpc-train in Release and trains BMPC on
# cartpole-swingup (MuJoCo) for 10,000 steps (its time: docs/performance.md); extra
# arguments go to bmpc-train (e.g. --steps 100000 for the full-length run).
: "${BMPC_BUILD_DIR:=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/build/main}"
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

bmpc_require "${BMPC_TRAIN_PARTS[@]}"
# The cpu preset for every task size (the other presets: -DBMPC_DMC_PRESETS="cpu;small;1m;5m").
bmpc_build "${BMPC_TRAIN_OPTIONS[@]}" -DBMPC_DMC_PRESETS=cpu -DBMPC_DMC_RECIPES=bmpc -- bmpc-train bmpc-eval
if [ "$BMPC_CONFIGURE_ONLY" = 1 ]; then exit 0; fi
out="$BMPC_ROOT/out/cartpole-swingup"
echo "== training BMPC on cartpole-swingup (returns 0-1000; random actions score about 25)"
t0=$SECONDS
"$BMPC_BUILD_DIR/examples/mujoco/bmpc-train" --task cartpole-swingup --preset cpu --threads 2 \
  --steps 10000 --eval-every 2000 --eval-episodes 5 --checkpoint-every 2000 --out "$out" "$@"
echo "== trained in $((SECONDS - t0)) s"
/usr/bin/python3 "$BMPC_ROOT/examples/mujoco/plot_curves.py" "$out" --out "$out/curves.png"
echo "learning curve: $out/curves.png"
echo "checkpoint:     $out/checkpoint.bin (evaluate: $BMPC_BUILD_DIR/examples/mujoco/bmpc-eval $out/checkpoint.bin)"
