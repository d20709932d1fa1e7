#!/usr/bin/env bash
# One shard of an afc campaign, as a task of a Slurm array job.
#
#   sbatch --array=0-3 docs/slurm/campaign.sbatch SCENARIO OUT SAMPLES [SEED]
#
# Every task runs the same command: `afc sweep` reads its shard from SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT and writes OUT/shard-<I>-of-<N>/. Merge the shards afterwards with
# `afc sweep-merge OUT/shard-*-of-<N> --out OUT/merged` (docs/slurm/submit.sh does both).
# AFC names the afc binary (default: afc on PATH).
#SBATCH --job-name=afc-sweep
#SBATCH --cpus-per-task=2
#SBATCH --output=slurm-%A_%a.out
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: sbatch --array=0-<N-1> $0 SCENARIO OUT SAMPLES [SEED]" >&2
  exit 2
fi
scenario=$1 out=$2 samples=$3 seed=${4:-1}
exec "${AFC:-afc}" sweep "$scenario" --samples "$samples" --seed "$seed" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out" --quiet
