#!/usr/bin/env bash
# bench/ros2_import.sh — `formlog import` of a 65 s bag (issue 24's target: <= 1 s): a
# periodic paper-lab run (the most messages of the built-in runs: every robot's true pose
# every 10 ms, 6500 commands each) exported with `formlog export`, then imported back with
# a mapping of its true poses and commands (fixtures/import-map.toml, strategy periodic).
# Prints a markdown row with the commit: hyperfine's median wall time and the peak memory.
#
# Usage: bench/ros2_import.sh    (REPS=N, default 7; NO_BUILD=1 skips the build)
# Requires hyperfine (apt-get install hyperfine).
set -euo pipefail
cd "$(dirname "$0")/.."
REPS=${REPS:-7}
[ -n "${NO_BUILD:-}" ] || cargo build --release --locked -q -p formlog
F=target/release/formlog
W=target/bench/ros2-import
mkdir -p "$W"
commit=$(git rev-parse --short HEAD)
[ -z "$(git status --porcelain -- core cli schemas Cargo.lock)" ] || commit="$commit + uncommitted changes"
"$F" record --strategy periodic --out "$W/periodic.mcap" --force >/dev/null 2>&1
"$F" export "$W/periodic.mcap" --format ros2 --out "$W/periodic_bag" --force >/dev/null
sed 's/^strategy = "centralized"/strategy = "periodic"/' fixtures/import-map.toml > "$W/map.toml"
json=$(mktemp)
hyperfine -N --style none --warmup 1 --runs "$REPS" --export-json "$json" \
  "$F import $W/periodic_bag --map $W/map.toml --out $W/imported.mcap --force" >/dev/null
median=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['results'][0]['median'])" "$json")
rm -f "$json"
peak=$( { /usr/bin/time -f %M "$F" import "$W/periodic_bag" --map "$W/map.toml" --out "$W/imported.mcap" --force >/dev/null; } 2>&1 )
bag_mb=$(du -sm "$W/periodic_bag" | cut -f1)
messages=$("$F" info "$W/imported.mcap" --json | python3 -c "import json,sys; print(json.load(sys.stdin)['message_count'])")
echo "| commit | bag | recording | import (median of $REPS) | peak memory |"
echo "|---|---|---|---|---|"
printf '| %s | %s MB | %s messages | %.3f s | %.1f MB |\n' "$commit" "$bag_mb" "$messages" "$median" "$(python3 -c "print($peak / 1024)")"
