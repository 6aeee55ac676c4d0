#!/usr/bin/env bash
# docs/cluster/sweep.sbatch — a formlog sweep as a Slurm job array, then the merge.
#
# Each array task computes one shard (formlog sweep --shard K/N) into its own directory on
# the shared file system; a second job, started only when every task succeeded
# (--dependency=afterok), joins the shards into the results one machine would write,
# byte for byte (docs/SWEEP.md).
#
# Submit from a directory on the shared file system, with formlog on the PATH of the
# compute nodes (cargo install --path cli --locked):
#
#     sbatch --array=1-16 docs/cluster/sweep.sbatch        # 16 shards
#
# The array's indices must be 1..N (N, the shard count, is the array's size); SWEEP_ARGS is
# the sweep, the same on every task.
# A task that dies (node failure, time limit) can be resubmitted with the same index and
# OUT (OUT=sweep-1234 sbatch --array=7 ...): it keeps the points it had finished
# (OUT/shard-7/points). The merge below then never runs (it waits for the whole first
# array); run it by hand: formlog sweep merge OUT/shard-* --out OUT/results.
#SBATCH --job-name=formlog-sweep
#SBATCH --cpus-per-task=4
#SBATCH --time=01:00:00
#SBATCH --output=formlog-sweep-%A_%a.log
set -euo pipefail

SWEEP_ARGS=${SWEEP_ARGS:-"--scenario paper-lab --vary controller.v0=1e-6:1e-2:log:13 --vary controller.t_max=1,2,5,10 --runs 100"}
OUT=${OUT:-sweep-${SLURM_ARRAY_JOB_ID}}
K=${SLURM_ARRAY_TASK_ID}
N=${SLURM_ARRAY_TASK_COUNT}

# rayon uses the CPUs Slurm gave the task, not the whole node.
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}

# shellcheck disable=SC2086  # SWEEP_ARGS is a list of arguments
formlog sweep $SWEEP_ARGS --shard "$K/$N" --out "$OUT/shard-$K"

# The last task to be scheduled submits the merge, held until the whole array succeeded.
if [ "$K" = "$SLURM_ARRAY_TASK_MAX" ]; then
  sbatch --dependency="afterok:${SLURM_ARRAY_JOB_ID}" --job-name=formlog-sweep-merge \
    --output="formlog-sweep-merge-%j.log" \
    --wrap="formlog sweep merge $OUT/shard-* --out $OUT/results"
fi
