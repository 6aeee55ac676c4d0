#!/usr/bin/env bash
# Benchmarks of recording, inspecting and replaying (release build, this machine).
#
#   bench/record_replay.sh            # all figures; needs `pip install mcap` for the cat comparison
#
# Prints, each as the median of several runs:
#   - record paper-lab periodic (65 s): wall time, real-time factor, messages/s, MB/s written
#   - info on a ~1 GB recording (built once under target/bench/): wall time, from the summary
#   - cat --format ndjson vs bench/cat_mcap.py (the public Python mcap package) on the 65 s file
#   - replay (re-execution) of paper-lab periodic and centralized: real-time factor
#   - peak RSS of replaying a one-hour recording
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release -q
F=target/release/formlog
W=target/bench
mkdir -p "$W"
REPS=${REPS:-5}

# Median of $REPS wall times (seconds) of a command.
median() {
  local times=()
  for _ in $(seq "$REPS"); do
    local s e
    s=$(date +%s.%N); "$@" >/dev/null 2>&1; e=$(date +%s.%N)
    times+=("$(echo "$e - $s" | bc -l)")
  done
  printf '%s\n' "${times[@]}" | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'
}

echo "== record: paper-lab periodic, 65 s"
t=$(median $F record --strategy periodic --out "$W/periodic.mcap" --force)
size=$(stat -c %s "$W/periodic.mcap")
msgs=$($F info "$W/periodic.mcap" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["message_count"])')
echo "wall ${t} s; real-time factor $(echo "65 / $t" | bc -l | xargs printf '%.0f')x; $msgs messages ($(echo "$msgs / $t" | bc -l | xargs printf '%.0f') msg/s); $(echo "$size / 1000000 / $t" | bc -l | xargs printf '%.1f') MB/s written ($(echo "$size / 1000000" | bc -l | xargs printf '%.1f') MB)"

echo "== info on a ~1 GB recording"
if [ ! -f "$W/1gb.mcap" ]; then
  $F record --strategy periodic --set run.duration=5300 --out "$W/1gb.mcap" --force
fi
echo "file $(stat -c %s "$W/1gb.mcap") bytes; info wall $(REPS=10 median $F info "$W/1gb.mcap") s (median of 10)"

echo "== cat --format ndjson vs the Python mcap package (65 s periodic file)"
tr=$(median $F cat "$W/periodic.mcap")
tp=$(REPS=3 median python3 bench/cat_mcap.py "$W/periodic.mcap")
cmp <($F cat "$W/periodic.mcap" | md5sum) <(python3 bench/cat_mcap.py "$W/periodic.mcap" | md5sum) && echo "identical output"
echo "formlog ${tr} s, python ${tp} s: $(echo "$tp / $tr" | bc -l | xargs printf '%.1f')x faster"

echo "== replay (re-execution), 65 s recordings"
for s in periodic centralized; do
  $F record --strategy $s --out "$W/$s.mcap" --force 2>/dev/null
  t=$(median $F replay "$W/$s.mcap")
  echo "$s: wall ${t} s, real-time factor $(echo "65 / $t" | bc -l | xargs printf '%.0f')x"
done

echo "== replay RSS on a one-hour recording (paper-lab periodic, 3600 s)"
if [ ! -f "$W/hour.mcap" ]; then
  $F record --strategy periodic --set run.duration=3600 --out "$W/hour.mcap" --force
fi
/usr/bin/time -f "replay of $(stat -c %s "$W/hour.mcap") bytes: wall %e s, peak RSS %M KB" $F replay "$W/hour.mcap" >/dev/null
/usr/bin/time -f "diff of the hour with itself: wall %e s, peak RSS %M KB" $F diff "$W/hour.mcap" "$W/hour.mcap" >/dev/null
/usr/bin/time -f "cat of the hour: wall %e s, peak RSS %M KB" $F cat "$W/hour.mcap" >/dev/null
