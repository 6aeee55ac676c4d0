#!/usr/bin/env bash
# bench/all.sh — every row of the speed targets (issue "Speed") in one run, as a markdown
# table with the commit: each figure the median of several repetitions (hyperfine), each
# comparison (the raw mcap read, the Python mcap package) timed side by side in the same run.
#
#   row                                              target
#   record paper-lab periodic, 65 s                  >= 500x real time
#   compare --runs 100 --radius 2 (3 strategies)     <= 2.0 s wall
#   one periodic paper-lab run (library)             <= 20 ms
#   replay of the periodic recording vs a raw read   <= 2x the raw read
#   diff 600 s periodic vs 600 s centralized         <= 4 s, peak RSS bounded
#   cat --format ndjson vs Python mcap               >= 25x faster
#
# Usage: bench/all.sh     (REPS=N repetitions per row, default 7; NO_BUILD=1 skips the build)
# Requires hyperfine (apt-get install hyperfine), python3 with `pip install mcap`, GNU time.
# On a shared machine the wall figures are noisy: the load average is printed with them.
set -euo pipefail
shopt -s inherit_errexit
cd "$(dirname "$0")/.."
REPS=${REPS:-7}
if [ -z "${NO_BUILD:-}" ]; then
  cargo build --release --locked -q -p formlog
  cargo build --release --locked -q -p formlog-core --example raw_read --example single_run
fi
F=target/release/formlog
RAW=target/release/examples/raw_read
W=target/bench
mkdir -p "$W"
commit=$(git rev-parse --short HEAD)
[ -z "$(git status --porcelain -- core cli schemas Cargo.lock)" ] || commit="$commit + uncommitted changes"
load_before=$(cut -d' ' -f1 /proc/loadavg)

# Median seconds of each command (one hyperfine run, commands interleaved by hyperfine's
# order), one per line. The first argument is the number of runs. A command that fails
# stops the script (a fast failure must not pass for a fast run); IGNORE_EXIT=1 accepts
# any exit code, for `diff`, which exits 1 when it finds differences.
medians() {
  local runs=$1 json ignore=()
  shift
  [ -z "${IGNORE_EXIT:-}" ] || ignore=(-i)
  json=$(mktemp)
  hyperfine -N "${ignore[@]}" --style none --warmup 1 --runs "$runs" --export-json "$json" "$@" >/dev/null
  python3 -c 'import json,sys; [print(r["median"]) for r in json.load(open(sys.argv[1]))["results"]]' "$json"
  rm -f "$json"
}
fmt() { python3 -c "import sys; print(format(eval(sys.argv[1]), sys.argv[2]))" "$1" "$2"; }
verdict() { python3 -c "import sys; print('met' if eval(sys.argv[1]) else '**missed**')" "$1"; }

# The recordings the reading rows use (made once per commit; the periodic one is remade
# by the record row anyway).
"$F" record --strategy periodic --out "$W/periodic.mcap" --force >/dev/null 2>&1
for s in periodic centralized; do
  "$F" record --strategy $s --set run.duration=600 --out "$W/long-$s.mcap" --force >/dev/null 2>&1
done

# 1. record
t_rec=$(medians "$REPS" "$F record --strategy periodic --out $W/rec.mcap --force")
# 2. the Table 2 study
t_cmp=$(medians "$(( REPS < 5 ? REPS : 5 ))" "$F compare --runs 100 --radius 2 --json")
# 3. one library run (the example prints its own median of 15)
t_lib=$(target/release/examples/single_run paper-lab periodic 15)
# 4. replay against the raw read, side by side
mapfile -t rr < <(medians "$REPS" "$F replay $W/periodic.mcap" "$RAW $W/periodic.mcap")
# 5. diff of the long recordings (exit 1: differences found), and its peak RSS
t_diff=$(IGNORE_EXIT=1 medians 3 "$F diff $W/long-periodic.mcap $W/long-centralized.mcap")
rss_diff=$( /usr/bin/time -f %M "$F" diff "$W/long-periodic.mcap" "$W/long-centralized.mcap" 2>&1 >/dev/null | tail -n1 || true)
# 6. cat against Python, side by side (same bytes out)
if ! cmp -s <("$F" cat "$W/periodic.mcap") <(python3 bench/cat_mcap.py "$W/periodic.mcap"); then
  echo "all.sh: WARNING: formlog cat and bench/cat_mcap.py print different bytes" >&2
fi
mapfile -t cc < <(medians "$REPS" "$F cat $W/periodic.mcap --format ndjson" "python3 bench/cat_mcap.py $W/periodic.mcap")

echo "bench/all.sh at commit $commit, $(nproc) cores, load average $load_before before / $(cut -d' ' -f1 /proc/loadavg) after; medians of $REPS runs (compare: $(( REPS < 5 ? REPS : 5 )), diff: 3)"
echo
echo "| job | measured | target | |"
echo "|---|---|---|---|"
echo "| \`record\` paper-lab periodic, 65 s | $(fmt "65/$t_rec" .0f)× real time ($(fmt "$t_rec" .3f) s) | ≥ 500× | $(verdict "65/$t_rec >= 500") |"
echo "| \`compare --runs 100 --radius 2\` | $(fmt "$t_cmp" .2f) s | ≤ 2.0 s | $(verdict "$t_cmp <= 2.0") |"
echo "| one periodic paper-lab run (library, median of 15) | $t_lib ms | ≤ 20 ms | $(verdict "$t_lib <= 20") |"
echo "| \`replay\` periodic 65 s vs raw mcap read | $(fmt "${rr[0]}" .3f) s vs $(fmt "${rr[1]}" .3f) s: $(fmt "${rr[0]}/${rr[1]}" .2f)× | ≤ 2× | $(verdict "${rr[0]}/${rr[1]} <= 2") |"
echo "| \`diff\` 600 s periodic vs 600 s centralized | $(fmt "$t_diff" .2f) s, peak RSS $(fmt "$rss_diff/1024" .1f) MB | ≤ 4 s, bounded | $(verdict "$t_diff <= 4") |"
echo "| \`cat --format ndjson\` vs Python \`mcap\` | $(fmt "${cc[0]}" .3f) s vs $(fmt "${cc[1]}" .3f) s: $(fmt "${cc[1]}/${cc[0]}" .1f)× faster | ≥ 25× | $(verdict "${cc[1]}/${cc[0]} >= 25") |"
