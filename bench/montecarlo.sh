#!/usr/bin/env bash
# bench/montecarlo.sh — wall time of the paper's Table 2 study through the CLI, and the
# parallel speed-up.
#
# What it measures: the wall-clock time of
#
#     formlog compare --runs 100 --json [ARGS...]
#
# (100 Monte Carlo runs × 3 strategies of the built-in paper-lab scenario by default,
# 65 s simulated each), once with RAYON_NUM_THREADS=1 and once with rayon's default
# thread count (one per core). Each configuration is run REPS times (default 5); the
# median is reported, and the speed-up is median(1 thread) / median(default).
# Each line also shows the run's CPU time and the CPU time other processes used
# meanwhile (from /proc/stat); a run during which others used more than BUSY_CPU
# CPU-seconds (default 0.5) is discarded and repeated, up to 5 tries, because a
# concurrent build or test run on a 2-core machine skews the figure badly.
# Output (JSON) goes to /dev/null; before timing, the script checks that both thread
# counts print byte-identical JSON (parallelism must not change results).
#
# Targets (2-core machine): default-thread median ≤ 5 s, speed-up ≥ 1.8×.
# The script reports whether they are met; it exits 0 either way (it measures, it does
# not gate), and non-zero only if the build or a run fails.
#
# Usage:
#     bench/montecarlo.sh                          # paper-lab, 5 repetitions
#     REPS=9 bench/montecarlo.sh                   # more repetitions
#     bench/montecarlo.sh --scenario paper-sim     # extra arguments go to `compare`
#     NO_BUILD=1 bench/montecarlo.sh               # skip `cargo build --release`
#     BUSY_CPU=1000 bench/montecarlo.sh            # keep every run, however busy the machine
#
# Requires: cargo (unless NO_BUILD=1 and target/release/formlog exists), /usr/bin/time
# (GNU time) or, as a fallback, bash's own clock, and awk.
set -euo pipefail
shopt -s inherit_errexit  # a failing run inside $(...) stops the script too
cd "$(dirname "$0")/.."

REPS="${REPS:-5}"
BUSY_CPU="${BUSY_CPU:-0.5}"
BIN="${CARGO_TARGET_DIR:-target}/release/formlog"
ARGS=(compare --runs 100 --json "$@")

if [ -z "${NO_BUILD:-}" ]; then
  echo "== cargo build --release" >&2
  cargo build --release --quiet -p formlog
fi
[ -x "$BIN" ] || { echo "montecarlo.sh: $BIN not found; build it with cargo build --release" >&2; exit 1; }

# CPU time (s) used so far by the whole machine, from /proc/stat (Linux); "" elsewhere.
machine_cpu() {
  [ -r /proc/stat ] || { echo ""; return; }
  awk -v hz="$(getconf CLK_TCK)" '/^cpu / { printf "%.2f\n", ($2 + $3 + $4 + $7 + $8) / hz; exit }' /proc/stat
}

# One timed run of the binary, with the given environment assignments (e.g.
# RAYON_NUM_THREADS=1) in front. Prints "WALL CPU OTHER": wall seconds, CPU seconds of
# the run (user + sys), and CPU seconds other processes used meanwhile ("-" when unknown).
timed_run() {
  local out wall user sys c0 c1
  c0=$(machine_cpu)
  if [ -x /usr/bin/time ]; then
    out="$( { env "$@" /usr/bin/time -f '%e %U %S' "$BIN" "${ARGS[@]}" >/dev/null; } 2>&1 )" || {
      echo "montecarlo.sh: run failed: $out" >&2; exit 1; }
    # GNU time prints its figures last; anything before them is the program's stderr.
    read -r wall user sys <<<"$(printf '%s\n' "$out" | tail -n 1)"
  else
    local TIMEFORMAT='%R %U %S'
    out="$( { time env "$@" "$BIN" "${ARGS[@]}" >/dev/null 2>&1; } 2>&1 )" || {
      echo "montecarlo.sh: run failed" >&2; exit 1; }
    read -r wall user sys <<<"$out"
  fi
  c1=$(machine_cpu)
  awk -v w="$wall" -v u="$user" -v s="$sys" -v a="$c0" -v b="$c1" 'BEGIN {
    other = (a == "" || b == "") ? "-" : sprintf("%.1f", (b - a) - (u + s)); if (other + 0 < 0) other = "0.0"
    printf "%s %.2f %s\n", w, u + s, other }'
}

# A run, repeated while other processes used more than BUSY_CPU CPU-seconds during it
# (another build or test run on the machine skews the figure); at most 5 tries.
measure() {
  local r other tries=0
  while :; do
    r=$(timed_run "$@")
    other=${r##* }
    tries=$((tries + 1))
    if [ "$other" = "-" ] || [ "$tries" -ge 5 ] || awk -v o="$other" -v m="$BUSY_CPU" 'BEGIN { exit !(o <= m) }'; then
      echo "$r"; return
    fi
    echo "  (discarded a run: other processes used ${other} CPU-s meanwhile; retrying)" >&2
    sleep 5
  done
}

median() { sort -g | awk '{ v[NR] = $1 } END { if (NR % 2) print v[(NR + 1) / 2]; else printf "%.3f\n", (v[NR / 2] + v[NR / 2 + 1]) / 2 }'; }

cores=$(nproc 2>/dev/null || echo "?")
echo "formlog ${ARGS[*]}"
echo "machine: $cores cores ($(uname -m)); $REPS repetitions per configuration; median reported"

# Same results whatever the thread count.
if ! cmp -s <(RAYON_NUM_THREADS=1 "$BIN" "${ARGS[@]}") <("$BIN" "${ARGS[@]}"); then
  echo "montecarlo.sh: WARNING: the JSON differs between 1 thread and the default" >&2
fi

declare -a serial=() parallel=()
for ((i = 1; i <= REPS; i++)); do
  r1=$(measure RAYON_NUM_THREADS=1)
  rd=$(measure)
  read -r s s_cpu s_other <<<"$r1"
  read -r p p_cpu p_other <<<"$rd"
  serial+=("$s")
  parallel+=("$p")
  printf '  rep %d: 1 thread %6.2f s (cpu %5.2f s, others %s)   default %6.2f s (cpu %5.2f s, others %s)\n' \
    "$i" "$s" "$s_cpu" "$s_other" "$p" "$p_cpu" "$p_other"
done

ms=$(printf '%s\n' "${serial[@]}" | median)
mp=$(printf '%s\n' "${parallel[@]}" | median)
speedup=$(awk -v s="$ms" -v p="$mp" 'BEGIN { printf "%.2f", s / p }')

echo "median wall, RAYON_NUM_THREADS=1: ${ms} s"
echo "median wall, default threads:     ${mp} s"
echo "parallel speed-up:                ${speedup}x"
awk -v p="$mp" -v x="$speedup" 'BEGIN {
  printf "target wall <= 5 s:   %s\n", (p <= 5.0 ? "met" : "NOT met")
  printf "target speed-up >= 1.8x: %s\n", (x >= 1.8 ? "met" : "NOT met")
}'
