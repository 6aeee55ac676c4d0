#!/usr/bin/env bash
# bench/two_commands.sh — the README's two commands, timed as a new reader meets them: on a
# fresh clone, with an empty target directory (the crates already downloaded).
#
#     cargo run --release -- compare
#     cargo test --workspace --release
#
# For each: wall time, the CPU time it used (its processes and their children), and the CPU
# time the rest of the machine used meanwhile (from /proc/stat: on a shared machine that is
# what other builds took from it), with the load averages before and after. For the second
# it also splits the build from the test run (cargo's "Finished … in" line) and lists every
# crate both commands compiled other than formlog's own three: the test command must reuse
# the release build (docs/ARCHITECTURE.md, "Build and test time"), so that list should say
# "none".
#
# Target: both commands together ≤ 6 min on a 2-core machine. The script measures; it
# exits non-zero only when a command fails. "Cold" means no compiled crate: the clone has a
# target directory of its own, empty; cargo's download cache (~/.cargo/registry) is left as
# it is, so a crate not downloaded yet is downloaded during the first command.
#
# Usage:
#     bench/two_commands.sh                # the commit checked out here (committed files only)
#     REV=abc1234 bench/two_commands.sh    # another commit
#     KEEP=1 bench/two_commands.sh         # keep the clone, its target directory and logs
#
# Requires: git, cargo, /usr/bin/time; about 3 GB free under $TMPDIR (default /tmp), all
# removed at the end (on success and on failure) unless KEEP is set. Takes the two
# commands' time (minutes).
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
commit=$(git -C "$repo" rev-parse --verify "${REV:-HEAD}^{commit}")
work=$(mktemp -d "${TMPDIR:-/tmp}/formlog-two-commands.XXXXXX")
cleanup() {
  if [ -n "${KEEP:-}" ]; then echo "kept: $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

git clone -q --no-checkout "$repo" "$work/formlog"
cd "$work/formlog"
git checkout -q --detach "$commit"
# Nothing compiled may come from elsewhere: the clone's own, empty target directory, no
# compiler cache wrapper, no extra flags that would make the build another one.
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR RUSTC_WRAPPER CARGO_BUILD_RUSTC_WRAPPER RUSTFLAGS CARGO_ENCODED_RUSTFLAGS
[ ! -e target ] || { echo "the clone has a target directory already" >&2; exit 1; }
commit=$(git rev-parse --short HEAD)

ticks=$(getconf CLK_TCK)
# Busy CPU time of the whole machine so far, in clock ticks (user, nice, system, irq, softirq).
machine_ticks() { awk '/^cpu /{print $2 + $3 + $4 + $7 + $8}' /proc/stat; }
loadavg() { cut -d' ' -f1-3 /proc/loadavg; }

# run NAME COMMAND...: runs it, logs to NAME.log, prints one line and sets $wall.
run() {
  local name=$1; shift
  local before_load before_ticks after_ticks own others
  before_load=$(loadavg)
  before_ticks=$(machine_ticks)
  if ! /usr/bin/time -f "%e %U %S" -o "$name.time" "$@" > "$name.log" 2>&1; then
    echo "$name: \`$*\` failed; the end of $name.log:" >&2
    tail -30 "$name.log" >&2
    exit 1
  fi
  after_ticks=$(machine_ticks)
  read -r wall user sys < "$name.time"
  own=$(awk -v u="$user" -v s="$sys" 'BEGIN { printf "%.0f", u + s }')
  others=$(awk -v a="$after_ticks" -v b="$before_ticks" -v t="$ticks" -v o="$own" \
    'BEGIN { x = (a - b) / t - o; printf "%.0f", x < 0 ? 0 : x }')
  printf '%-34s %s wall, %4d CPU-s; others used %4d CPU-s meanwhile; load %s -> %s\n' \
    "\`$*\`" "$(mmss "$wall")" "$own" "$others" "$before_load" "$(loadavg)"
}
mmss() { awk -v t="$1" 'BEGIN { printf "%dm %04.1fs", int(t / 60), t - 60 * int(t / 60) }'; }
compiled() { grep -E '^ *Compiling ' "$1" | awk '{print $2 " " $3}' | sort -u; }

echo "commit $commit; $(nproc) cores; an empty target directory in $work/formlog"
run first cargo run --release -- compare
wall1=$wall
run second cargo test --workspace --release
wall2=$wall

build2=$(grep -E 'Finished .release. profile' second.log | head -1 | sed -E 's/.* in //')
tests=$(grep -E '^test result:' second.log | awk '{n += $4} END {print n}')
echo "first:  $(compiled first.log | wc -l) crates compiled"
echo "second: $(compiled second.log | wc -l) compiled (formlog's own test targets among them), build ${build2}, then ${tests} tests passed"
both=$(comm -12 <(compiled first.log) <(compiled second.log) | grep -vE '^formlog(-core|-schemas)? ' || true)
echo "compiled by both commands (besides formlog's own): ${both:-none}"
echo "together: $(mmss "$(awk -v a="$wall1" -v b="$wall2" 'BEGIN { print a + b }')") (target: 6 min)"
