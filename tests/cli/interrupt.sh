#!/bin/sh
# Run by CTest: interrupt.sh SAC WORK SIGNAL. A `sac train` of a million steps gets SIGNAL (INT or
# TERM) once it has logged its first episode; it must exit with 128 + the signal's number, say at
# which step it stopped, and leave a checkpoint of that step and its logs. Resumed by the command
# the message prints, pasted into the shell, to 150 more steps, the run goes on from that step and
# ends normally. The run's folder has a space and a quote in its name, which that command quotes.
set -eu
. "$(dirname "$0")/first_episode.sh"
sac=$1
work=$2
sig=$3
rm -rf "$work"
mkdir -p "$work"
run="$work/Bob's run"
"$sac" train --env pendulum --hidden 64 --batch-size 32 --start-steps 100 --threads 1 --steps 1000000 --eval-every 0 \
  --eval-episodes 1 --no-plot --out "$run" >"$work/out.txt" 2>"$work/err.txt" &
pid=$!
# The first episode (200 steps) is in metrics.csv after the chunk that ends it: the handlers are
# in place long before that.
wait_for_first_episode "$run/metrics.csv" "$pid" "$work/err.txt"
kill "-$sig" "$pid"
rc=0
wait "$pid" || rc=$?
case "$sig" in
  INT) expected=130 ;;
  TERM) expected=143 ;;
  *) echo "SIGNAL is INT or TERM"; exit 1 ;;
esac
if [ "$rc" -ne "$expected" ]; then
  echo "exit code $rc, expected $expected:"; cat "$work/err.txt"; exit 1
fi
step=$(sed -n "s/^sac train: interrupted by SIG$sig at step \\([0-9]*\\) of 1000000: saved .*/\\1/p" "$work/err.txt")
if [ -z "$step" ]; then
  echo "no 'interrupted at step' message:"; cat "$work/err.txt"; exit 1
fi
quoted="'$work/Bob'\\''s run"
if ! grep -qxF "  sac train --config $quoted/options.ini' --resume $quoted/checkpoint.safetensors' --out $quoted'" "$work/err.txt"; then
  echo "no resume command:"; cat "$work/err.txt"; exit 1
fi
resume=$(sed -n 's/^  sac train \(--config .*\)$/\1/p' "$work/err.txt")
# The chunks end at multiples of 100 steps, and the run had passed step 200.
if [ $((step % 100)) -ne 0 ] || [ "$step" -lt 200 ]; then
  echo "stopped at step $step"; exit 1
fi
test -s "$run/checkpoint.safetensors"
# Every episode that ended before the stop is logged.
episodes=$(grep -c '^episode,' "$run/metrics.csv")
if [ "$episodes" -ne $((step / 200)) ]; then
  echo "$episodes episodes logged at step $step"; exit 1
fi
# Resumed by the printed command as the shell reads it (with fewer steps to go), it goes on from
# that step.
total=$((step + 150))
eval "\"\$sac\" train $resume --steps $total" >"$work/resumed.txt" 2>&1 || {
  echo "the resume failed:"; cat "$work/resumed.txt"; exit 1
}
if ! grep -q "^pendulum: $total steps, $((total - 100)) updates in" "$work/resumed.txt"; then
  echo "the resumed run did not reach step $total:"; cat "$work/resumed.txt"; exit 1
fi
tail -n 1 "$run/eval.csv" | grep -q "^$total,"
echo "interrupted at step $step with exit code $rc; resumed to $total"
