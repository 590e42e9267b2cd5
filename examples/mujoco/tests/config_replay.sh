#!/usr/bin/env bash
# A run's config.toml replays it: `bmpc-train --config FOLDER/config.toml` writes the
# same metrics.csv and checkpoint.bin; a setting given beside --config wins over the file;
# an online run's file replays online.
#   config_replay.sh BMPC_TRAIN FOLDER SETTINGS...
set -euo pipefail
train=$1 out=$2
shift 2
rm -rf "$out"
"$train" --task pendulum-swingup --threads 1 --steps 1000 --seed-steps 500 --eval-every 500 --eval-episodes 1 \
  --no-timing --seed 3 "$@" --out "$out/first"
"$train" --config "$out/first/config.toml" --threads 1 --no-timing --out "$out/replay"
cmp "$out/first/metrics.csv" "$out/replay/metrics.csv" || { echo "FAIL: the replay wrote other metrics"; exit 1; }
cmp "$out/first/checkpoint.bin" "$out/replay/checkpoint.bin" || { echo "FAIL: the replay wrote another checkpoint"; exit 1; }
cmp "$out/first/config.toml" "$out/replay/config.toml" || { echo "FAIL: the replay's configuration differs"; exit 1; }
"$train" --config "$out/first/config.toml" --threads 1 --no-timing --steps 500 --planner.temperature 0.25 \
  --out "$out/changed"
grep -q '^planner.temperature = 0.25$' "$out/changed/config.toml" || { echo "FAIL: the setting did not win"; exit 1; }
grep -q '^total_steps = 500$' "$out/changed/config.toml" || { echo "FAIL: --steps did not win"; exit 1; }
grep -q '^planner.num_samples = 64$' "$out/changed/config.toml" || { echo "FAIL: the file's setting was lost"; exit 1; }
grep -q '^seed = 3$' "$out/changed/config.toml" || { echo "FAIL: the file's seed was lost"; exit 1; }
# An online run's file replays online, with its [online] settings.
"$train" --task pendulum-swingup --threads 1 --steps 600 --seed-steps 500 --eval-every 1000 --eval-episodes 1 \
  --no-timing --seed 3 "$@" --online --control-period-ms 1 --update-ratio 0.5 --out "$out/online"
"$train" --config "$out/online/config.toml" --threads 1 --no-timing --control-period-ms 1 --out "$out/online_replay" \
  > "$out/online_replay.log"
grep -q '^online: control period' "$out/online_replay.log" || { echo "FAIL: the online run's file did not replay online"; exit 1; }
grep -q '^update_ratio = 0.5$' "$out/online_replay/config.toml" || { echo "FAIL: the online settings were lost"; exit 1; }
echo "PASS"
