#!/bin/sh
# Run by CTest: folder_in_use.sh SAC WORK. While a `sac train` runs in a folder, a second run
# there (with --overwrite, which would write over its files) is refused with exit code 2 and
# changes nothing, and so is a `sac ablate` that has the folder among its runs' (before any of
# them starts); once the first has ended, even by kill -9, the folder takes a run again.
set -eu
. "$(dirname "$0")/first_episode.sh"
sac=$1
work=$2
rm -rf "$work"
mkdir -p "$work"
run="$work/ablation/single-q-seed0"  # a run folder of the ablation below
# Starts a run of a million steps in $run and waits for its first logged episode.
start_long_run() {
  "$sac" train --env pendulum --hidden 64 --batch-size 32 --start-steps 100 --threads 1 --steps 1000000 --eval-every 0 \
    --eval-episodes 1 --no-plot --quiet --out "$run" --overwrite 2>"$work/err.txt" &
  pid=$!
  wait_for_first_episode "$run/metrics.csv" "$pid" "$work/err.txt"
}
start_long_run
rc=0
"$sac" train --env pendulum --steps 10 --quiet --no-plot --out "$run" --overwrite 2>"$work/second.txt" || rc=$?
if [ "$rc" -ne 2 ] || ! grep -q "is in use by another sac train or sac ablate run" "$work/second.txt"; then
  kill -9 "$pid"; echo "a second run in a folder in use: exit code $rc:"; cat "$work/second.txt"; exit 1
fi
if ! grep -q '^episode,200,' "$run/metrics.csv"; then
  kill -9 "$pid"; echo "the refused run changed the first one's metrics.csv"; exit 1
fi
# An ablation one of whose run folders is in use is refused before any run starts.
rc=0
"$sac" ablate --env pendulum --steps 10 --seeds 1 --quiet --no-plot --overwrite --out "$work/ablation" 2>"$work/ablate.txt" || rc=$?
if [ "$rc" -ne 2 ] || ! grep -q "single-q-seed0 is in use by another sac train or sac ablate run" "$work/ablate.txt" ||
   [ -e "$work/ablation/auto-alpha-seed0" ]; then
  kill -9 "$pid"; echo "an ablation over a folder in use: exit code $rc:"; cat "$work/ablate.txt"; ls "$work/ablation"; exit 1
fi
kill -INT "$pid"
wait "$pid" || true
"$sac" train --env pendulum --steps 10 --quiet --no-plot --out "$run" --overwrite || { echo "a run after the first ended was refused"; exit 1; }
start_long_run
kill -9 "$pid"
wait "$pid" || true
"$sac" train --env pendulum --steps 10 --quiet --no-plot --out "$run" --overwrite || { echo "a run after kill -9 was refused"; exit 1; }
echo "a folder in use was refused; free again after the run ended, and after kill -9"
