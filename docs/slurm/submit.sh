#!/usr/bin/env bash
# Submits an afc campaign as a Slurm array job of SHARDS tasks, and the merge as a job that
# starts when every task has succeeded. Prints the two job ids.
#
#   docs/slurm/submit.sh SCENARIO OUT SAMPLES SHARDS [SEED]
#
# The merged campaign lands in OUT/merged. A task stopped by preemption or its time limit is
# requeued and resumes (docs/slurm/campaign.sbatch); the merge waits for it. AFC names the afc binary (default: afc on PATH);
# extra sbatch options can be given in SBATCH_OPTS (e.g. "--partition=long").
set -euo pipefail
if [ $# -lt 4 ]; then
  echo "usage: $0 SCENARIO OUT SAMPLES SHARDS [SEED]" >&2
  exit 2
fi
scenario=$1 out=$2 samples=$3 shards=$4 seed=${5:-1}
here=$(cd "$(dirname "$0")" && pwd)
afc=${AFC:-afc}
mkdir -p "$out"
# shellcheck disable=SC2086 # SBATCH_OPTS is a list of options
array=$(sbatch --parsable ${SBATCH_OPTS:-} --array=0-$((shards - 1)) \
  --output="$out/slurm-%A_%a.out" "$here/campaign.sbatch" "$scenario" "$out" "$samples" "$seed")
array=${array%%;*}
# shellcheck disable=SC2086
merge=$(sbatch --parsable ${SBATCH_OPTS:-} --dependency=afterok:"$array" --job-name=afc-merge \
  --output="$out/slurm-%j-merge.out" \
  --wrap "$afc sweep-merge $out/shard-*-of-$shards --out $out/merged")
echo "$array ${merge%%;*}"
