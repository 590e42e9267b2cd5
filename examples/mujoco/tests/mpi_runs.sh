#!/usr/bin/env bash
# mpi_runs.sh MPIRUN BMPC_TRAIN BMPC_EVAL DIR [settings...]: bmpc-train --mpi on 2
# processes, twice, gives identical metrics on both ranks; a run stopped at 500 steps and
# resumed gives the same files; both ranks hold the same network policy; a resume with
# another process count is refused.
set -euo pipefail
mpirun=$1 train=$2 eval=$3 dir=$4
shift 4
rm -rf "$dir"
common=(--task pendulum-swingup --preset cpu --threads 1 --steps 1000 --seed-steps 500 --eval-every 500
  --eval-episodes 2 --no-timing "$@")
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/a" | tee "$dir.log"
grep -q "2 processes: batch [0-9]* per process" "$dir.log"
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/b" > /dev/null
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/c" --stop-at 500 > /dev/null
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/c" --resume "$dir/c/checkpoint.bin" > /dev/null
for rank in "" rank1/; do
  cmp "$dir/a/${rank}metrics.csv" "$dir/b/${rank}metrics.csv"
  cmp "$dir/a/${rank}metrics.csv" "$dir/c/${rank}metrics.csv"
done
# The ranks trained on different data: their training rows differ, their losses (averaged) not.
if cmp -s "$dir/a/metrics.csv" "$dir/a/rank1/metrics.csv"; then exit 1; fi
[ "$(cut -d, -f9-12 "$dir/a/metrics.csv")" = "$(cut -d, -f9-12 "$dir/a/rank1/metrics.csv")" ]
one=$("$eval" "$dir/a/checkpoint.bin" --policy network --episodes 2 --threads 1 | grep "network policy: returns")
two=$("$eval" "$dir/a/rank1/checkpoint.bin" --policy network --episodes 2 --threads 1 | grep "network policy: returns")
[ "$one" = "$two" ]
# One process cannot continue a run of two.
if "$train" "${common[@]}" --steps 1500 --out "$dir/d" --resume "$dir/a/checkpoint.bin" 2> "$dir/d.err"; then exit 1; fi
grep -q "written by a run of 2 process(es); resume it with as many, not 1" "$dir/d.err"
echo PASS
