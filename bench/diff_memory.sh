#!/usr/bin/env bash
# bench/diff_memory.sh — peak RSS and time of `formlog diff` of a periodic against a
# centralized paper-lab recording of each length given (seconds), to show that memory stays
# bounded as recordings grow: the messages waiting for their partner are held up to
# MAX_DIFF_HELD_BYTES (core/src/config/limits.rs) and spill to temporary files beyond it.
# With SPILL=1 each pair is also rewritten without its per-topic counts
# (bench/mcap_without_counts.py, needs `pip install mcap`), so nearly everything waits.
#
#   bench/diff_memory.sh               # 60 s and 600 s
#   bench/diff_memory.sh 60 600 3600   # the longest takes about 20 s to record, 15 s to diff
# Requires GNU time (/usr/bin/time). NO_BUILD=1 skips the build.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q -p formlog
F=target/release/formlog
W=target/bench
mkdir -p "$W"
lengths=("$@")
[ ${#lengths[@]} -gt 0 ] || lengths=(60 600)

# "wall s, user+sys CPU s, peak RSS KB" of a diff (exit 1, differences found, is expected).
measure() {
  { /usr/bin/time -f "%e s wall, %U+%S s CPU, %M KB peak RSS" "$F" diff "$1" "$2" 2>&1 >/dev/null || true; } | tail -n1
}

echo "| length | files (periodic + centralized) | diff | without counts (SPILL=1) |"
echo "|---|---|---|---|"
for s in "${lengths[@]}"; do
  p="$W/dm-$s-periodic.mcap" c="$W/dm-$s-centralized.mcap"
  for strategy in periodic centralized; do
    "$F" record --strategy $strategy --set run.duration="$s" --out "$W/dm-$s-$strategy.mcap" --force >/dev/null 2>&1
  done
  size="$(( $(stat -c %s "$p") / 1000000 )) + $(( $(stat -c %s "$c") / 1000000 )) MB"
  spill="–"
  if [ -n "${SPILL:-}" ]; then
    python3 bench/mcap_without_counts.py "$p" "$W/dm-$s-p-nc.mcap"
    python3 bench/mcap_without_counts.py "$c" "$W/dm-$s-c-nc.mcap"
    spill=$(measure "$W/dm-$s-p-nc.mcap" "$W/dm-$s-c-nc.mcap")
  fi
  echo "| $s s | $size | $(measure "$p" "$c") | $spill |"
done
