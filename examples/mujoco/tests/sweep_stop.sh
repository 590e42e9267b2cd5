#!/usr/bin/env bash
# A SIGTERM to scripts/sweep.sh reaches its runs: each bmpc-train stops at its episode end
# with a checkpoint, the sweep exits with 130, and no run is left going on its own.
#   sweep_stop.sh SWEEP_SH BMPC_TRAIN FOLDER
set -euo pipefail
sweep=$1 train=$2 out=$3
rm -rf "$out"
mkdir -p "$out"
# Two runs side by side of random steps only (the seed phase): see stop_on_signal.sh.
BMPC_SWEEP_TRAIN=$train bash "$sweep" --task pendulum-swingup --seeds 1-2 --parallel 2 --steps 200000 \
  --out "$out" -- --seed-steps 200000 --eval-episodes 0 > "$out/sweep.log" 2>&1 &
pid=$!
logs=("$out/pendulum-swingup-bmpc-cpu-s1.log" "$out/pendulum-swingup-bmpc-cpu-s2.log")
for log in "${logs[@]}"; do
  for _ in $(seq 200); do grep -qs "^bmpc on" "$log" && break; sleep 0.05; done
done
kill -TERM "$pid"
code=0
wait "$pid" || code=$?
cat "$out/sweep.log" "${logs[@]}"
left=$(pgrep -f -- "--out $out/" || true)
[ -z "$left" ] || { pkill -KILL -f -- "--out $out/"; echo "FAIL: runs left going after the sweep ended: $left"; exit 1; }
[ "$code" = 130 ] || { echo "FAIL: the sweep's exit code is $code, expected 130"; exit 1; }
for seed in 1 2; do
  grep -Eq "stopped at step [0-9]+ of 200000; continue with --resume" "${logs[seed - 1]}" ||
    { echo "FAIL: seed $seed did not stop on the signal"; exit 1; }
  [ -f "$out/pendulum-swingup-bmpc-cpu-s$seed/checkpoint.bin" ] || { echo "FAIL: seed $seed has no checkpoint"; exit 1; }
done
echo "PASS"
