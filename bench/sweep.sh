#!/usr/bin/env bash
# bench/sweep.sh — points per second of a sweep through the CLI, and the parallel speed-up.
#
# What it measures: the wall-clock time of
#
#     formlog sweep --vary controller.v0=1e-6:1e-2:log:13 --runs 5 --out DIR [ARGS...]
#
# (13 points × 3 strategies × 5 Monte Carlo runs of the built-in paper-lab scenario by
# default, 195 runs of 65 s simulated), into a fresh DIR each time, once with
# RAYON_NUM_THREADS=1 and once with rayon's default thread count (one per core). Each is
# run REPS times (default 3); the median is reported, as points per second and as the
# speed-up median(1 thread) / median(default). Before timing, the script checks that both
# thread counts write byte-identical results.csv, results.json and pareto.svg.
# The load average is printed: on a shared 2-core machine another build skews the figure.
#
# Usage:
#     bench/sweep.sh                          # the V0 sweep above
#     REPS=5 bench/sweep.sh --runs 10         # extra arguments go to `sweep`
#     NO_BUILD=1 bench/sweep.sh               # skip `cargo build --release`
set -euo pipefail
cd "$(dirname "$0")/.."

REPS="${REPS:-3}"
BIN="${CARGO_TARGET_DIR:-target}/release/formlog"
POINTS=13
ARGS=(sweep --vary controller.v0=1e-6:1e-2:log:$POINTS --runs 5 "$@")

if [ -z "${NO_BUILD:-}" ]; then
  cargo build --release --quiet -p formlog
fi
[ -x "$BIN" ] || { echo "sweep.sh: $BIN not found; build it with cargo build --release" >&2; exit 1; }

SCRATCH=$(mktemp -d)
trap 'rm -rf "$SCRATCH"' EXIT

# Wall seconds of one sweep into a fresh directory, with the given environment in front.
timed() {
  local dir start end
  dir=$(mktemp -d -p "$SCRATCH")
  start=$(date +%s.%N)
  env "$@" "$BIN" "${ARGS[@]}" --out "$dir/out" >/dev/null
  end=$(date +%s.%N)
  awk -v a="$start" -v b="$end" 'BEGIN { printf "%.3f\n", b - a }'
}

median() { sort -g | awk '{ v[NR] = $1 } END { if (NR % 2) print v[(NR + 1) / 2]; else printf "%.3f\n", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

echo "formlog ${ARGS[*]}"
echo "machine: $(nproc) cores ($(uname -m)); load average $(cut -d' ' -f1-3 /proc/loadavg); $REPS repetitions"

env RAYON_NUM_THREADS=1 "$BIN" "${ARGS[@]}" --out "$SCRATCH/one" >/dev/null
"$BIN" "${ARGS[@]}" --out "$SCRATCH/all" >/dev/null
for f in results.csv results.json pareto.svg; do
  cmp -s "$SCRATCH/one/$f" "$SCRATCH/all/$f" || echo "sweep.sh: WARNING: $f differs between 1 thread and the default" >&2
done

serial=() parallel=()
for ((i = 1; i <= REPS; i++)); do
  s=$(timed RAYON_NUM_THREADS=1)
  p=$(timed)
  serial+=("$s")
  parallel+=("$p")
  echo "  rep $i: 1 thread $s s, default $p s"
done
ms=$(printf '%s\n' "${serial[@]}" | median)
mp=$(printf '%s\n' "${parallel[@]}" | median)
awk -v s="$ms" -v p="$mp" -v n="$POINTS" 'BEGIN {
  printf "median wall, 1 thread: %s s (%.2f points/s)\n", s, n / s
  printf "median wall, default:  %s s (%.2f points/s)\n", p, n / p
  printf "parallel speed-up:     %.2fx\n", s / p
}'
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
