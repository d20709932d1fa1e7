#!/usr/bin/env bash
# One shard of an afc campaign, as a task of a Slurm array job.
#
#   sbatch --array=0-3 docs/slurm/campaign.sbatch SCENARIO OUT SAMPLES [SEED]
#
# Every task runs the same command: `afc sweep` reads its shard from SLURM_ARRAY_TASK_ID and
# SLURM_ARRAY_TASK_COUNT and writes OUT/shard-<I>-of-<N>/. Merge the shards afterwards with
# `afc sweep-merge OUT/shard-*-of-<N> --out OUT/merged` (docs/slurm/submit.sh does both).
# AFC names the afc binary (default: afc on PATH).
#
# Stopped tasks resume: the same command on the same folder runs only what is left.
# * preemption: Slurm sends SIGTERM (afc stops and writes what it has) and, with --requeue,
#   puts the task back in the queue;
# * time limit: SIGUSR1 comes 120 s before it (--signal=B:USR1@120, to this script only);
#   the trap stops afc and, once afc has exited, requeues this task itself;
# * `scancel --batch --signal=TERM <job>_<task>`: afc stops, the task is not requeued
#   (`scontrol requeue <job>_<task>` resumes it).
#SBATCH --job-name=afc-sweep
#SBATCH --cpus-per-task=2
#SBATCH --output=slurm-%A_%a.out
#SBATCH --requeue
#SBATCH --signal=B:USR1@120
set -euo pipefail
if [ $# -lt 3 ]; then
  echo "usage: sbatch --array=0-<N-1> $0 SCENARIO OUT SAMPLES [SEED]" >&2
  exit 2
fi
scenario=$1 out=$2 samples=$3 seed=${4:-1}
echo "afc-sweep: task ${SLURM_ARRAY_TASK_ID:-?} of job ${SLURM_ARRAY_JOB_ID:-?}, start ${SLURM_RESTART_COUNT:-0}" >&2
# afc runs in the background so that the traps run while it works; SIGTERM is not ignored by
# a background job (SIGINT would be)
"${AFC:-afc}" sweep "$scenario" --samples "$samples" --seed "$seed" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --out "$out" --quiet &
afc_pid=$!
requeue=""
# (Slurm signals afc itself too on preemption or scancel; afc takes a repeat of the same
# signal within 100 ms as the same request)
trap 'kill -TERM "$afc_pid" 2>/dev/null || true' TERM
trap 'requeue=1; kill -TERM "$afc_pid" 2>/dev/null || true' USR1
status=0
while :; do
  wait "$afc_pid" && status=0 || status=$?
  # a trapped signal ends `wait` early: wait again while afc finishes its files
  kill -0 "$afc_pid" 2>/dev/null || break
done
if [ -n "$requeue" ] && [ "$status" = 130 ]; then
  echo "afc-sweep: stopped before the time limit; requeueing ${SLURM_JOB_ID}" >&2
  scontrol requeue "$SLURM_JOB_ID"
fi
exit "$status"
