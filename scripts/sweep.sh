#!/usr/bin/env bash
# Runs bmpc-train over a set of tasks and seeds, one after another or side by side, each
# run in out/sweep/<task>-<recipe>-<preset>-s<seed>. Rerunning the same command resumes:
# a finished run is skipped, an interrupted one continues from its checkpoint (exactly:
# docs/reliability.md), a run not started yet starts. Ctrl-C or a SIGTERM to the sweep
# stops every running run at its episode end with a checkpoint (tested by
# examples/mujoco/tests/sweep_stop.sh).
#
#   bash scripts/sweep.sh --task cartpole-swingup --seeds 1-3 --steps 100000
#   bash scripts/sweep.sh --task pendulum-swingup --task reacher-easy --seeds 1,2 --parallel 2 -- --planner.iterations 4
#
# Options: --task T (repeatable; default cartpole-swingup), --seeds 1-3 or 1,4,7
# (default 1), --recipe R (bmpc), --preset P (cpu), --steps N (100000), --parallel N
# (runs side by side, default 1; each run gets nproc / N planner threads), --out DIR
# (out/sweep), --nice (lowest CPU priority); after `--`, options for every bmpc-train.
# Then plot: /usr/bin/python3 examples/mujoco/plot_curves.py out/sweep/<task>-* --out curves.png
: "${BMPC_BUILD_DIR:=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/build/main}"
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

tasks=() seeds="1" recipe=bmpc preset=cpu steps=100000 parallel=1 out="$BMPC_ROOT/out/sweep" nice=() extra=()
while [ "$#" -gt 0 ]; do
  case "$1" in
    --task) tasks+=("$2"); shift 2 ;;
    --seeds) seeds=$2; shift 2 ;;
    --recipe) recipe=$2; shift 2 ;;
    --preset) preset=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --parallel) parallel=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --nice) nice=(nice -n 19); shift ;;
    --) shift; extra=("$@"); break ;;
    *) echo "error: unknown option '$1' (see the head of $0)" >&2; exit 2 ;;
  esac
done
[ "${#tasks[@]}" -gt 0 ] || tasks=(cartpole-swingup)
case "$parallel" in '' | *[!0-9]* | 0) echo "error: --parallel needs a positive number" >&2; exit 2 ;; esac
seed_list=()
for part in ${seeds//,/ }; do
  if [[ "$part" =~ ^([0-9]+)-([0-9]+)$ ]]; then
    for ((s = BASH_REMATCH[1]; s <= BASH_REMATCH[2]; ++s)); do seed_list+=("$s"); done
  elif [[ "$part" =~ ^[0-9]+$ ]]; then
    seed_list+=("$part")
  else
    echo "error: --seeds takes 1-3 or 1,4,7, not '$seeds'" >&2
    exit 2
  fi
done
threads=$(( BMPC_JOBS / parallel > 0 ? BMPC_JOBS / parallel : 1 ))

# BMPC_SWEEP_TRAIN: a bmpc-train already built (the test suite's); otherwise build one.
train="${BMPC_SWEEP_TRAIN:-}"
if [ -z "$train" ]; then
  bmpc_require "${BMPC_TRAIN_PARTS[@]}"
  bmpc_build "${BMPC_TRAIN_OPTIONS[@]}" -DBMPC_DMC_PRESETS="$preset" -DBMPC_DMC_RECIPES="$recipe" -- bmpc-train bmpc-eval
  train="$BMPC_BUILD_DIR/examples/mujoco/bmpc-train"
fi
mkdir -p "$out"

pids=()
trap 'kill -TERM "${pids[@]}" 2>/dev/null; wait; exit 130' INT TERM
run_one() {  # task seed
  local dir="$out/$1-$recipe-$preset-s$2" resume=()
  [ -f "$dir/checkpoint.bin" ] && resume=(--resume "$dir/checkpoint.bin")
  echo "== $1 seed $2 -> $dir (${resume[*]:-new run}; log $dir.log)"
  exec "${nice[@]}" "$train" --task "$1" --recipe "$recipe" --preset "$preset" --seed "$2" --steps "$steps" \
    --threads "$threads" --out "$dir" "${resume[@]}" "${extra[@]}" > "$dir.log" 2>&1
}
failed=0
for task in "${tasks[@]}"; do
  for seed in "${seed_list[@]}"; do
    while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do wait -n || failed=1; done
    run_one "$task" "$seed" &
    pids+=($!)
  done
done
while [ "$(jobs -rp | wc -l)" -gt 0 ]; do wait -n || failed=1; done
[ "$failed" = 0 ] || { echo "error: a run failed; see the logs in $out" >&2; exit 1; }
echo "done: $out (plot: /usr/bin/python3 $BMPC_ROOT/examples/mujoco/plot_curves.py $out/<task>-* --out curves.png)"
