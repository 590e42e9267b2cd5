#!/usr/bin/env bash
# SIGTERM ends bmpc-train at the next episode end with a checkpoint and exit code 143,
# and the run resumes from that checkpoint to its end.
#   stop_on_signal.sh BMPC_TRAIN FOLDER
set -euo pipefail
train=$1 out=$2
rm -rf "$out"
# A run of random steps only (the seed phase) takes about a second; the signal lands inside it
# or, on a busy machine, before the first episode (a checkpoint at step 0).
args=(--task pendulum-swingup --preset cpu --threads 1 --steps 200000 --seed-steps 200000 --eval-episodes 0 --out "$out")
"$train" "${args[@]}" > "$out.log" 2>&1 &
pid=$!
for _ in $(seq 200); do grep -q "^bmpc on" "$out.log" && break; sleep 0.05; done
kill -TERM "$pid"
code=0
wait "$pid" || code=$?
cat "$out.log"
[ "$code" = 143 ] || { echo "FAIL: exit code $code, expected 143"; exit 1; }
grep -q "stopping with a checkpoint at the end of this episode" "$out.log" || { echo "FAIL: no stop message"; exit 1; }
grep -Eq "stopped at step [0-9]+ of 200000; continue with --resume" "$out.log" ||
  { echo "FAIL: not stopped before the run's end"; exit 1; }
[ -f "$out/checkpoint.bin" ] || { echo "FAIL: no checkpoint"; exit 1; }
"$train" "${args[@]}" --resume "$out/checkpoint.bin" > "$out.resumed.log" 2>&1
cat "$out.resumed.log"
grep -q "step 200000/200000" "$out.resumed.log" || { echo "FAIL: the resumed run did not finish"; exit 1; }
echo "PASS"
