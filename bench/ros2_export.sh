#!/usr/bin/env bash
# bench/ros2_export.sh — `formlog export --format ros2` against the `rosbags` Python package
# writing the same messages (issue 24's target: export >= 10x as fast), on a 65 s periodic
# paper-lab recording (the most messages of the built-in runs), as a markdown row with the
# commit.
#
# formlog's figure is the whole verb: reading the recording (zstd, JSON), mapping, CDR and
# the bag's files, synced. rosbags' figure is only its writing: its message objects are decoded
# from formlog's bag into memory first, untimed (bench/rosbags_write.py), then serialized
# and written. Both are medians of REPS runs (hyperfine for formlog), wall time and CPU time
# (user + system; formlog reads ahead on a second thread). On a shared machine the wall
# figures depend on the load, printed with them; the CPU ratio much less.
#
# Usage: bench/ros2_export.sh    (REPS=N, default 7; NO_BUILD=1 skips the build)
# Requires hyperfine (apt-get install hyperfine) and python3 with `pip install rosbags`.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
REPS=${REPS:-7}
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q -p formlog
F=target/release/formlog
W=target/bench/ros2
mkdir -p "$W"
commit=$(git rev-parse --short HEAD)
[ -z "$(git status --porcelain -- core cli schemas Cargo.lock)" ] || commit="$commit + uncommitted changes"
load_before=$(cut -d' ' -f1 /proc/loadavg)

"$F" record --strategy periodic --out "$W/periodic.mcap" --force >/dev/null 2>&1
json=$(mktemp)
# Each run writes a new bag, as rosbags does: the old one is removed untimed (replacing it
# with --force would time the removal of 45 MB too).
hyperfine -N --style none --warmup 1 --runs "$REPS" --export-json "$json" --prepare "rm -rf $W/bag" \
  "$F export $W/periodic.mcap --format ros2 --out $W/bag" >/dev/null
read -r t_formlog cpu_formlog < <(python3 -c 'import json,sys; r=json.load(open(sys.argv[1]))["results"][0]; print(r["median"], r["user"] + r["system"])' "$json")
rm -f "$json"
read -r t_rosbags cpu_rosbags messages < <(python3 bench/rosbags_write.py "$W/bag" ros2/formlog_msgs/msg "$W/rosbags-bag" "$REPS")
load_after=$(cut -d' ' -f1 /proc/loadavg)

python3 - "$commit" "$messages" "$t_formlog" "$t_rosbags" "$cpu_formlog" "$cpu_rosbags" "$load_before" "$load_after" <<'PY'
import sys
commit, n = sys.argv[1], int(sys.argv[2])
ours, theirs, cpu_ours, cpu_theirs = map(float, sys.argv[3:7])
lb, la = sys.argv[7:9]
ratio = theirs / ours
print("| commit | messages | formlog export: wall (CPU) | rosbags write: wall (CPU) | wall ratio | CPU ratio | target (wall) | load |")
print("|---|---|---|---|---|---|---|---|")
print(f"| {commit} | {n} | {ours:.3f} s ({cpu_ours:.3f} s) | {theirs:.3f} s ({cpu_theirs:.3f} s) "
      f"| {ratio:.1f}x | {cpu_theirs / cpu_ours:.1f}x | >= 10x: {'met' if ratio >= 10 else '**missed**'} | {lb} -> {la} |")
PY
