#!/usr/bin/env bash
# bench/results.sh — regenerates docs/RESULTS.md from what this commit's build prints:
# Tables 1–3 next to the paper's, d_RMS against d_L2, and packet loss at 5, 10 and 20 %
# over seeds 1–20. Takes about a minute on a 2-core machine after the build.
#
# Usage: bench/results.sh            (NO_BUILD=1 to skip `cargo build --release`)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "${NO_BUILD:-}" ]; then
  cargo build --release --locked -q
fi
commit=$(git rev-parse --short HEAD)
if [ -n "$(git status --porcelain -- core cli schemas fixtures Cargo.lock)" ]; then
  commit="$commit + uncommitted changes"
fi
python3 bench/results.py target/release/formlog docs/RESULTS.md.partial "$commit"
mv docs/RESULTS.md.partial docs/RESULTS.md
echo "wrote docs/RESULTS.md (commit $commit)"
