#!/bin/bash
# Join the shards generate_shard.sbatch wrote into RUN/dataset (the same files one run writes):
#
#   sbatch --dependency=afterok:$jid scripts/slurm/merge_shards.sbatch /scratch/gcmp
#
# GCMP_DATA overrides the command.
#SBATCH --job-name=gcmp-merge
#SBATCH --cpus-per-task=2
#SBATCH --time=02:00:00
#SBATCH --output=%x-%j.out
set -euo pipefail
run=$1
${GCMP_DATA:-gcmp-data} merge "$run"/part-* --out "$run/dataset"
