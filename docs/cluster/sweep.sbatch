#!/usr/bin/env bash
# docs/cluster/sweep.sbatch — a formlog sweep as a Slurm job array, then the merge.
#
# Each array task computes one shard (formlog sweep --shard K/N) into its own directory on
# the shared file system; a second job, started only when every task succeeded
# (--dependency=afterok), joins the shards into the results one machine would write,
# byte for byte (docs/SWEEP.md).
#
# Submit from a directory on the shared file system, with formlog on the PATH of the
# compute nodes (cargo install --path cli --locked --profile dist):
#
#     SHARDS=16 sbatch --array=1-16 docs/cluster/sweep.sbatch
#
# SHARDS is N, the shard count: the array's indices are 1..SHARDS. It is given, never taken
# from the array's size, so a resubmitted part of the array computes the same shards.
# SWEEP_ARGS is the sweep, the same on every task; OUT (default sweep-JOBID) the directory.
#
# One CPU per task by default, which fits any node. On larger nodes give each task more
# (the command line overrides the line below), and check first that the request fits:
#
#     SHARDS=16 sbatch --test-only --cpus-per-task=4 --array=1-16 docs/cluster/sweep.sbatch
#
# A request no node can satisfy fails there at once ("Requested node configuration is not
# available"); a plain sbatch would accept it and leave it pending (Reason=PartitionConfig).
#
# A task that dies (node failure, time limit, scancel) is resubmitted with the same index,
# SHARDS and OUT; it keeps the points it had finished (OUT/shard-7/points):
#
#     OUT=sweep-1234 SHARDS=16 sbatch --array=7 docs/cluster/sweep.sbatch
#
# The first array's merge is then cancelled by Slurm (its dependency can no longer be met:
# --kill-on-invalid-dep=yes), and the resubmitted array submits a merge of its own, held
# until it succeeded, which joins all the shards. Several lost tasks: --array=3,7,12.
#SBATCH --job-name=formlog-sweep
#SBATCH --cpus-per-task=1
#SBATCH --time=01:00:00
#SBATCH --output=formlog-sweep-%A_%a.log
set -euo pipefail

SWEEP_ARGS=${SWEEP_ARGS:-"--scenario paper-lab --vary controller.v0=1e-6:1e-2:log:13 --vary controller.t_max=1,2,5,10 --runs 100"}
OUT=${OUT:-sweep-${SLURM_ARRAY_JOB_ID}}
K=${SLURM_ARRAY_TASK_ID}
N=${SHARDS:?"set SHARDS, the shard count (the array's indices are 1..SHARDS): SHARDS=16 sbatch --array=1-16 ..."}
case $N in '' | *[!0-9]* | 0*)
  echo "sweep.sbatch: SHARDS=$N: must be a whole number >= 1" >&2
  exit 2
  ;;
esac
if [ "$K" -gt "$N" ]; then
  echo "sweep.sbatch: array index $K is beyond SHARDS=$N (the indices are 1..$N)" >&2
  exit 2
fi

# rayon uses the CPUs Slurm gave the task, not the whole node.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

# shellcheck disable=SC2086  # SWEEP_ARGS is a list of arguments
formlog sweep $SWEEP_ARGS --shard "$K/$N" --out "$OUT/shard-$K"

# The array's last task submits the merge, held until the whole array succeeded and
# cancelled by Slurm if it cannot (a task failed or was cancelled).
if [ "$K" = "$SLURM_ARRAY_TASK_MAX" ]; then
  sbatch --dependency="afterok:${SLURM_ARRAY_JOB_ID}" --kill-on-invalid-dep=yes \
    --job-name=formlog-sweep-merge --output="formlog-sweep-merge-%j.log" \
    --wrap="formlog sweep merge $OUT/shard-* --out $OUT/results"
fi
