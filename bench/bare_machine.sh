#!/usr/bin/env bash
# bench/bare_machine.sh — the README's test command, `cargo test --workspace --release`, as
# a new reader runs it on a machine where nothing was installed by hand:
#
# - in a fresh clone of the commit (committed files only), with a target directory of its
#   own, so the tests' Python environment (tests/common/python.rs) is made afresh from the
#   package registry;
# - with `python3` a virtual environment that has no third-party package at all (first on
#   the PATH; user site-packages off), so nothing installed by hand can stand in;
# - with every port of the field-loopback scenario (17800–17823, UDP and TCP on 127.0.0.1)
#   held by another process throughout, as another program or another test run may hold
#   them: no test may need one.
#
# It passes when the command passes; it prints the test count and the time taken.
#
# Usage:
#     bench/bare_machine.sh                 # the commit checked out here
#     REV=abc1234 bench/bare_machine.sh     # another commit
#     KEEP=1 bench/bare_machine.sh          # keep the clone and its logs
#
# Requires: git, cargo, python3 with its venv module, the package registry (PyPI, or pip's
# configured index); about 3 GB under $TMPDIR (default /tmp), removed at the end unless
# KEEP is set. Cold, it takes the README's two commands' time (minutes).
set -euo pipefail

repo=$(cd "$(dirname "$0")/.." && pwd)
commit=$(git -C "$repo" rev-parse --verify "${REV:-HEAD}^{commit}")
work=$(mktemp -d "${TMPDIR:-/tmp}/formlog-bare.XXXXXX")
holder=
cleanup() {
  if [ -n "$holder" ]; then kill "$holder" 2>/dev/null || true; wait "$holder" 2>/dev/null || true; fi
  if [ -n "${KEEP:-}" ]; then echo "kept: $work"; else rm -rf "$work"; fi
}
trap cleanup EXIT

git clone -q --no-checkout "$repo" "$work/formlog"
git -C "$work/formlog" checkout -q --detach "$commit"
unset CARGO_TARGET_DIR CARGO_BUILD_TARGET_DIR RUSTC_WRAPPER CARGO_BUILD_RUSTC_WRAPPER

# The bare Python: a venv of the machine's python3 with nothing in it.
python3 -m venv "$work/bare"
if "$work/bare/bin/python3" -c 'import rosbags' 2>/dev/null; then
  echo "the bare venv imports rosbags: it is not bare" >&2
  exit 1
fi
export PATH="$work/bare/bin:$PATH" PYTHONNOUSERSITE=1
unset PYTHONPATH VIRTUAL_ENV

# Another process holding every field-loopback port until it is killed.
"$work/bare/bin/python3" - "$work/held" <<'PY' &
import socket, sys, time
held = []
for port in range(17800, 17824):
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        s = socket.socket(socket.AF_INET, kind)
        try:
            s.bind(("127.0.0.1", port))
            if kind == socket.SOCK_STREAM:
                s.listen()
            held.append(s)
        except OSError:
            pass  # another program holds it already: held all the same
open(sys.argv[1], "w").write(f"{len(held)}\n")
time.sleep(3600)
PY
holder=$!
for _ in $(seq 100); do [ -s "$work/held" ] && break; sleep 0.1; done
[ -s "$work/held" ] || { echo "the port holder did not start" >&2; exit 1; }
echo "commit $(git -C "$work/formlog" rev-parse --short HEAD); python3 is $(command -v python3) (no packages);" \
  "this holder took $(cat "$work/held") of the 48 field-loopback sockets (others held the rest)"
# Proof the hold is effective: field-loopback's own ports cannot be bound.
if python3 -c 'import socket; socket.socket(socket.AF_INET, socket.SOCK_DGRAM).bind(("127.0.0.1", 17800))' 2>/dev/null; then
  echo "port 17800 is free despite the holder" >&2
  exit 1
fi

cd "$work/formlog"
start=$(date +%s)
if ! cargo test --workspace --release > test.log 2>&1; then
  echo "\`cargo test --workspace --release\` failed; the end of its log:" >&2
  grep -E '^(test .* FAILED|failures:|---- )' test.log | head -20 >&2 || true
  tail -40 test.log >&2
  exit 1
fi
tests=$(grep -E '^test result:' test.log | awk '{n += $4} END {print n}')
echo "\`cargo test --workspace --release\` passed: $tests tests in $(( $(date +%s) - start )) s" \
  "(the rosbags environment made in target/tmp/: $(ls target/tmp | grep -c '^python-rosbags.*[0-9]$'))"
