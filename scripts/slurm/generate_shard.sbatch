#!/bin/bash
# One shard of a gcmp dataset per SLURM array task; merge_shards.sbatch joins them (docs: README.md,
# "Generating on a cluster"). The shard count is the array's size, the shard index the task's place in it:
#
#   jid=$(sbatch --parsable --array=0-15 scripts/slurm/generate_shard.sbatch /scratch/gcmp \
#         --config configs/data/default.yaml --num-scenes 200000 --seed 0)
#   sbatch --dependency=afterok:$jid scripts/slurm/merge_shards.sbatch /scratch/gcmp
#
# Arguments: the run folder (shards go to RUN/part-<index>), then gcmp-data generate's own options.
# A task that is requeued or rerun continues its shard (--resume). GCMP_DATA overrides the command.
#SBATCH --job-name=gcmp-data
#SBATCH --cpus-per-task=8
#SBATCH --time=08:00:00
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
run=$1
shift
count=${SLURM_ARRAY_TASK_COUNT:?submit with sbatch --array=0-N}
index=$((SLURM_ARRAY_TASK_ID - ${SLURM_ARRAY_TASK_MIN:-0}))
${GCMP_DATA:-gcmp-data} generate "$@" --out "$run/part-$index" --num-shards "$count" --shard-index "$index" \
    --workers "${SLURM_CPUS_PER_TASK:-1}" --resume --no-progress
