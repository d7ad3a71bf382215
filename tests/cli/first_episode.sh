# Sourced by the CLI test scripts: wait_for_first_episode METRICS PID ERR waits until the run
# PID has logged its first episode in METRICS; if the run ends first, or 120 s pass, it prints
# why (and ERR, the run's stderr) and exits 1.
wait_for_first_episode() {
  waited=0
  until grep -q '^episode,' "$1" 2>/dev/null; do
    if ! kill -0 "$2" 2>/dev/null; then
      echo "sac train ended before the test went on:"; cat "$3"; exit 1
    fi
    waited=$((waited + 1))
    if [ "$waited" -gt 1200 ]; then
      kill -9 "$2"; echo "no episode logged in 120 s"; exit 1
    fi
    sleep 0.1
  done
}
