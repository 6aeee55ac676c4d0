#!/usr/bin/env bash
# bench/slurm.sh — docs/cluster/sweep.sbatch on a real one-node Slurm, on loopback only.
#
# Installs Debian's slurm-wlm and munge (apt-get; root), starts munged, slurmctld and slurmd
# with a minimal slurm.conf written under a temporary directory, inside a network namespace
# of its own that has nothing but 127.0.0.1 (unshare --net), and then:
#   1. checks that a request no node can satisfy (--cpus-per-task above the node's CPUs)
#      fails at once with --test-only, as the script's header says;
#   2. submits the documented job (SHARDS=4 sbatch --array=1-4 …), waits for the array and
#      the merge it submits, and compares the merged bytes with an unsharded `formlog sweep`;
#   3. submits it again into a fresh OUT, cancels task 2 once it has stored a point but not
#      finished, checks that Slurm cancels the first array's merge rather than leave it
#      pending, runs the documented recovery (OUT=… SHARDS=4 sbatch --array=2 …), and
#      compares those merged bytes with the unsharded sweep too.
# It stops only the daemons it started (by their process ids) and removes its directory
# (KEEP=1 keeps it, with the daemons' logs). Every wait is bounded.
#
# Usage: bench/slurm.sh            (as root; NO_BUILD=1 to skip `cargo build --release`,
#                                   FORMLOG=path for another binary than target/release's)
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)

if [ "$(id -u)" != 0 ]; then
  echo "bench/slurm.sh: run as root: it installs packages and starts munged, slurmctld and slurmd" >&2
  exit 2
fi

if [ -z "${SLURM_BENCH_NETNS:-}" ]; then
  if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v munged >/dev/null; then
    echo "== apt-get install slurm-wlm munge"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null
  fi
  if [ -z "${NO_BUILD:-}" ]; then
    echo "== cargo build --release"
    cargo build --release --locked -q -p formlog
  fi
  # The rest in a network namespace holding only loopback: no daemon is reachable from,
  # and no job talks to, anything but 127.0.0.1.
  exec unshare --net env SLURM_BENCH_NETNS=1 "$0" "$@"
fi

ip link set lo up
# With 127.0.0.1 alone, slurmctld cannot look up its listening address and exits
# ("slurm_set_addr: Unable to resolve "(null)""): glibc's AI_ADDRCONFIG counts no address
# but 127.0.0.1 as configured. A second loopback address on lo (127.0.0.2, still 127/8,
# which nothing is sent to: every daemon and job uses 127.0.0.1) lets it start.
ip addr add 127.0.0.2/32 dev lo
F=${FORMLOG:-$repo/target/release/formlog}
[ -x "$F" ] || { echo "bench/slurm.sh: $F not found; build it with cargo build --release" >&2; exit 2; }
echo "== $(slurmctld -V), $(munged -V 2>&1 | head -1), $("$F" --version), $(nproc) CPUs"

T=$(mktemp -d /tmp/formlog-slurm.XXXXXX)
chmod 755 "$T" # munge's clients need to reach its socket through it
pids=()
stop() {
  local status=$?
  for pid in "${pids[@]}"; do
    kill "$pid" 2>/dev/null || true
  done
  for pid in "${pids[@]}"; do
    wait "$pid" 2>/dev/null || true
  done
  if [ "$status" != 0 ]; then
    echo "bench/slurm.sh: failed (exit $status); the daemons' logs:" >&2
    tail -n 15 "$T"/*.log >&2 2>/dev/null || true
  fi
  if [ -n "${KEEP:-}" ]; then echo "kept $T"; else rm -rf "$T"; fi
}
trap stop EXIT

# until SECONDS WHAT COMMAND…: runs COMMAND every 0.5 s until it succeeds, at most SECONDS.
until_ok() {
  local limit=$1 what=$2
  shift 2
  local end=$((SECONDS + limit))
  until "$@" >/dev/null 2>&1; do
    if [ "$SECONDS" -ge "$end" ]; then
      echo "bench/slurm.sh: $what: not within $limit s" >&2
      return 1
    fi
    sleep 0.5
  done
}

# munge: its own key, socket and files.
mkdir -m 755 "$T/munge"
head -c 1024 /dev/urandom >"$T/munge/munge.key"
chmod 400 "$T/munge/munge.key"
munged -F --socket="$T/munge/munge.sock" --key-file="$T/munge/munge.key" --log-file="$T/munged.log" \
  --pid-file="$T/munge/munged.pid" --seed-file="$T/munge/munged.seed" 2>>"$T/munged.log" &
pids+=($!)
until_ok 10 "munged up" munge -n -S "$T/munge/munge.sock"

cpus=$(nproc)
mkdir -p "$T/state" "$T/spool" "$T/work"
export SLURM_CONF=$T/slurm.conf
cat >"$SLURM_CONF" <<EOF
ClusterName=formlog-bench
SlurmctldHost=$(hostname)(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$T/munge/munge.sock
StateSaveLocation=$T/state
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
MpiDefault=none
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
JobCompType=jobcomp/none
AccountingStorageType=accounting_storage/none
ReturnToService=2
MinJobAge=3600
NodeName=bench NodeHostname=$(hostname) NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=bench Nodes=bench Default=YES MaxTime=INFINITE State=UP
EOF
slurmctld -D -f "$SLURM_CONF" 2>>"$T/slurmctld.log" &
pids+=($!)
until_ok 30 "slurmctld answers" scontrol ping
slurmd -D -f "$SLURM_CONF" -N bench 2>>"$T/slurmd.log" &
pids+=($!)
node_idle() { [ "$(sinfo -h -n bench -o %T)" = idle ]; }
until_ok 60 "node bench idle" node_idle
echo "== one-node Slurm up on 127.0.0.1: node bench, $cpus CPUs"

# The jobs find formlog on their PATH (sbatch passes the environment on).
mkdir "$T/bin"
ln -s "$F" "$T/bin/formlog"
export PATH=$T/bin:$PATH
# 8 points of 60 runs (3 strategies × 20), a few seconds each on one CPU: long enough to
# cancel a task between its two points.
export SWEEP_ARGS="--scenario paper-lab --vary controller.v0=1e-5,1e-4,1e-3,1e-2 --vary controller.t_max=1,5 --runs 20"
export SHARDS=4
script=$repo/docs/cluster/sweep.sbatch
cd "$T/work"

echo "== 1. a request larger than the node fails at once with --test-only"
if out=$(sbatch --test-only --cpus-per-task=$((cpus + 2)) --array=1-$SHARDS "$script" 2>&1); then
  echo "bench/slurm.sh: --test-only accepted $((cpus + 2)) CPUs per task on a $cpus-CPU node: $out" >&2
  exit 1
fi
echo "sbatch --test-only --cpus-per-task=$((cpus + 2)): $out"

echo "== the unsharded sweep"
t0=$SECONDS
# shellcheck disable=SC2086  # SWEEP_ARGS is a list of arguments
"$F" sweep $SWEEP_ARGS --out whole >/dev/null
echo "formlog sweep … --out whole: $((SECONDS - t0)) s"

state() { scontrol show job -o "$1" 2>/dev/null | grep -o 'JobState=[A-Z_]*' | sort | uniq -c | tr -s ' ' | tr '\n' ' '; }
# Waits (bounded) until job $1 (every task of an array) has left the queue.
finished() { [ -z "$(squeue -h -j "$1" -o %i 2>/dev/null)" ]; }
same_bytes() {
  for f in results.csv results.json pareto.svg; do
    cmp "whole/$f" "$1/results/$f"
  done
  echo "$1/results: results.csv, results.json, pareto.svg byte-identical to the unsharded sweep"
}
submit() { sbatch --parsable "$@" "$script" | cut -d';' -f1; }
merges() { scontrol show jobs -o | grep "JobName=formlog-sweep-merge" | grep -o 'JobId=[0-9]*' | cut -d= -f2; }

echo "== 2. SHARDS=$SHARDS sbatch --array=1-$SHARDS docs/cluster/sweep.sbatch"
t0=$SECONDS
job=$(OUT=first submit --array=1-$SHARDS)
until_ok 900 "array $job done" finished "$job"
echo "array $job: $(state "$job")after $((SECONDS - t0)) s"
merge=$(merges | tail -n 1)
[ -n "$merge" ] || { echo "bench/slurm.sh: no merge job was submitted" >&2; exit 1; }
until_ok 300 "merge $merge done" finished "$merge"
echo "merge $merge: $(state "$merge")after $((SECONDS - t0)) s"
same_bytes first

echo "== 3. a task cancelled mid-way, and the documented recovery"
t0=$SECONDS
job=$(OUT=second submit --array=1-$SHARDS)
has_point() { [ -n "$(ls second/shard-2/points 2>/dev/null)" ]; }
until_ok 900 "shard 2 stored a point" has_point
scancel "${job}_2"
until_ok 900 "array $job done" finished "$job"
echo "array $job: $(state "$job")after $((SECONDS - t0)) s"
echo "shard 2 kept $(ls second/shard-2/points | wc -l) of its $((8 / SHARDS)) points; shard file: $(ls second/shard-2/*.json 2>/dev/null || echo none)"
[ ! -e second/shard-2/shard-2-of-$SHARDS.json ] || { echo "bench/slurm.sh: task 2 had finished before it was cancelled" >&2; exit 1; }
first_merge=$(merges | tail -n 1)
[ "$first_merge" != "$merge" ] || { echo "bench/slurm.sh: the array's last task submitted no merge" >&2; exit 1; }
not_pending() { ! scontrol show job "$first_merge" | grep -q 'JobState=PENDING'; }
until_ok 120 "the first array's merge leaves the queue" not_pending
echo "its merge $first_merge: $(scontrol show job -o "$first_merge" | grep -o 'JobState=[A-Z]* Reason=[A-Za-z]*')"
[ ! -e second/results ] || { echo "bench/slurm.sh: a merge ran without shard 2" >&2; exit 1; }
echo "\$ OUT=second SHARDS=$SHARDS sbatch --array=2 docs/cluster/sweep.sbatch"
again=$(OUT=second submit --array=2)
until_ok 900 "array $again done" finished "$again"
echo "array $again: $(state "$again")after $((SECONDS - t0)) s"
merge=$(merges | tail -n 1)
[ "$merge" != "$first_merge" ] || { echo "bench/slurm.sh: the recovery submitted no merge" >&2; exit 1; }
until_ok 300 "merge $merge done" finished "$merge"
echo "merge $merge: $(state "$merge")after $((SECONDS - t0)) s"
grep -h "already in\|to compute" formlog-sweep-"$again"_2.log | head -n 1 || true
same_bytes second
echo "== bench/slurm.sh: done"
