#!/usr/bin/env bash
# bench/ros2_export.sh — `formlog export --format ros2` against the `rosbags` Python package
# writing the same messages (issue 24's target: export >= 10x as fast), on a 65 s periodic
# paper-lab recording (the most messages of the built-in runs), as a markdown row with the
# commit.
#
# formlog's figure is the whole verb: reading the recording (zstd, JSON), mapping, CDR and
# the bag's files, synced. rosbags' figure is only its writing: its message objects are decoded
# from formlog's bag into memory first, untimed (bench/rosbags_write.py), then serialized
# and written. The two run in REPS pairs, formlog's export into a new directory then
# rosbags' write, so that both sides of a pair see the same machine; the times are medians
# of the runs, the wall ratio the median of the pairs' ratios. CPU time is user + system
# (formlog reads ahead on a second thread). On a shared machine the wall figures depend on
# the load, printed with them.
#
# Usage: bench/ros2_export.sh    (REPS=N, default 11; NO_BUILD=1 skips the build)
# Requires python3 with `pip install rosbags`.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
REPS=${REPS:-11}
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q -p formlog
F=target/release/formlog
W=target/bench/ros2
mkdir -p "$W"
commit=$(git rev-parse --short HEAD)
[ -z "$(git status --porcelain -- core cli schemas Cargo.lock)" ] || commit="$commit + uncommitted changes"
load_before=$(cut -d' ' -f1 /proc/loadavg)

"$F" record --strategy periodic --out "$W/periodic.mcap" --force >/dev/null 2>&1
"$F" export "$W/periodic.mcap" --format ros2 --out "$W/bag" --force >/dev/null
read -r t_formlog cpu_formlog t_rosbags cpu_rosbags messages ratio < <(python3 bench/rosbags_write.py \
  "$W/bag" ros2/formlog_msgs/msg "$W/rosbags-bag" "$REPS" -- "$F" export "$W/periodic.mcap" --format ros2 --out "$W/bag")
load_after=$(cut -d' ' -f1 /proc/loadavg)

python3 - "$commit" "$messages" "$t_formlog" "$t_rosbags" "$cpu_formlog" "$cpu_rosbags" "$ratio" "$load_before" "$load_after" <<'PY'
import sys
commit, n = sys.argv[1], int(sys.argv[2])
ours, theirs, cpu_ours, cpu_theirs, ratio = map(float, sys.argv[3:8])
lb, la = sys.argv[8:10]
print("| commit | messages | formlog export: wall (CPU) | rosbags write: wall (CPU) | wall ratio | CPU ratio | target (wall) | load |")
print("|---|---|---|---|---|---|---|---|")
print(f"| {commit} | {n} | {ours:.3f} s ({cpu_ours:.3f} s) | {theirs:.3f} s ({cpu_theirs:.3f} s) "
      f"| {ratio:.1f}x | {cpu_theirs / cpu_ours:.1f}x | >= 10x: {'met' if ratio >= 10 else '**missed**'} | {lb} -> {la} |")
PY
