#!/usr/bin/env bash
# mpi_runs.sh MPIRUN BMPC_TRAIN BMPC_EVAL DIR [settings...]: bmpc-train --mpi on 2
# processes, twice, gives identical metrics on both ranks; a run stopped at 500 steps and
# resumed gives the same files; both ranks hold the same network policy; a resume with
# another process count is refused; a rank killed mid-run ends both, its checkpoints
# load and the run resumes to the same files; ranks one save apart resume from the
# checkpoint each kept before its latest.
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

# kill -9 of rank 1 after both ranks saved step 500 ends the run with mpirun's message.
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --checkpoint-every 500 --out "$dir/e" > "$dir/e.log" 2>&1 &
launcher=$!
for _ in $(seq 3000); do
  [ -f "$dir/e/checkpoint.bin" ] && [ -f "$dir/e/rank1/checkpoint.bin" ] && break
  sleep 0.02
done
rank1=
for pid in $(pgrep -f -- "--out $dir/e"); do
  if tr '\0' '\n' < "/proc/$pid/environ" 2> /dev/null | grep -qx OMPI_COMM_WORLD_RANK=1; then rank1=$pid; fi
done
[ -n "$rank1" ] || { echo "rank 1 of the run to kill was not found (finished already?)"; exit 1; }
kill -9 "$rank1"
if wait "$launcher"; then echo "mpirun succeeded although rank 1 was killed"; exit 1; fi
grep -q "rank 1 .*signal 9" "$dir/e.log"
for rank in "" rank1/; do
  "$eval" "$dir/e/${rank}checkpoint.bin" --policy network --episodes 1 --threads 1 | grep -q "network policy: returns"
done
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --checkpoint-every 500 --out "$dir/e" --resume "$dir/e/checkpoint.bin" > /dev/null
# Rank 1 one save behind rank 0 (killed before its save of step 1000): both resume from 500.
cp -r "$dir/c" "$dir/f"
[ -f "$dir/f/checkpoint.previous.bin" ]
mv "$dir/f/rank1/checkpoint.previous.bin" "$dir/f/rank1/checkpoint.bin"
cp -r "$dir/f" "$dir/g"
"$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/f" --resume "$dir/f/checkpoint.bin" > /dev/null
for rank in "" rank1/; do
  cmp "$dir/a/${rank}metrics.csv" "$dir/e/${rank}metrics.csv"
  cmp "$dir/a/${rank}metrics.csv" "$dir/f/${rank}metrics.csv"
done
# Without rank 0's previous checkpoint no step is common: refused, naming the reason.
rm "$dir/g/checkpoint.previous.bin"
if "$mpirun" -np 2 "$train" --mpi "${common[@]}" --out "$dir/g" --resume "$dir/g/checkpoint.bin" > /dev/null 2> "$dir/g.err"; then
  exit 1
fi
grep -q "are of different steps" "$dir/g.err"
echo PASS
