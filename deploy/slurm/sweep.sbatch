#!/usr/bin/env bash
# A parameter sweep of gimbald as a Slurm job array: array task I computes shard I of the
# sweep and writes $OUT/part-I.parquet. The output directory must be on a filesystem that
# every node sees (a shared scratch or home), since the tasks run wherever Slurm puts them.
#
# Submit from the directory the logs should go to (the --output path below is relative to
# it), naming the spec, and keep the job id for the merge:
#
#   jid=$(SPEC=$PWD/tests/sweep/basin.json sbatch --parsable deploy/slurm/sweep.sbatch)
#   jid=${jid%%;*}     # --parsable prints "id;cluster" on a multi-cluster setup
#
# sbatch passes the submitting shell's environment to the job (--export=ALL by default), so
# SPEC, OUT, SHARDS and GIMBALD can be set in front of the command like that. The results
# go to $OUT, by default ./sweep-<array job id>. Then submit the merge as a job that starts
# only once every array task has finished successfully:
#
#   sbatch --dependency=afterok:$jid --job-name=gimbald-merge --cpus-per-task=1 --mem=4G \
#     --time=00:30:00 --output=gimbald-merge-%j.out \
#     --wrap "gimbald sweep merge $PWD/sweep-$jid --out $PWD/sweep-$jid.parquet"
#
# (afterok on an array job id waits for all of its tasks.) If a task failed, the merge is
# never started (squeue shows it pending with reason DependencyNeverSatisfied; scancel it).
# Re-run only that shard, say 3, with the same shard count and output directory, then
# submit the merge again:
#
#   SPEC=... OUT=$PWD/sweep-$jid SHARDS=8 sbatch --array=3 deploy/slurm/sweep.sbatch
#
# SHARDS is needed there because that re-run array has a single task, so
# SLURM_ARRAY_TASK_COUNT is 1 (without SHARDS the script refuses an array that is not
# 0..N-1), and OUT because the new job has a new id. `gimbald sweep merge` refuses a
# directory in which a shard is missing or present twice, and names the shard. A run's row
# does not depend on the shard count, but every part of one merge must come from runs with
# the same count.
#
# The array size (0-7 below) is the shard count; the indexes must start at 0. A `%K` suffix
# (--array=0-7%4) limits how many run at once without changing the shard count.
#SBATCH --job-name=gimbald-sweep
#SBATCH --array=0-7
#SBATCH --ntasks=1
#SBATCH --cpus-per-task=2
#SBATCH --mem=1G
#SBATCH --time=01:00:00
#SBATCH --output=gimbald-sweep-%A_%a.out
set -euo pipefail

: "${SPEC:?set SPEC to the sweep spec (JSON), e.g. SPEC=\$PWD/tests/sweep/basin.json sbatch ...}"
: "${SLURM_ARRAY_TASK_ID:?not running as a Slurm array task (submit with sbatch --array)}"
OUT="${OUT:-${SLURM_SUBMIT_DIR:-$PWD}/sweep-${SLURM_ARRAY_JOB_ID:-local}}"
GIMBALD="${GIMBALD:-gimbald}"
# One thread per CPU Slurm gave the task (1 when --cpus-per-task is not set).
THREADS="${SLURM_CPUS_PER_TASK:-1}"

if [ -z "${SHARDS:-}" ]; then
  # The shard count is the array's size, which is only right for an array 0..N-1 without
  # gaps (--array=0-7, not 1-8, not 0-14:2, not a re-run of some indexes).
  : "${SLURM_ARRAY_TASK_COUNT:?no SLURM_ARRAY_TASK_COUNT: set SHARDS to the shard count}"
  last=$((SLURM_ARRAY_TASK_COUNT - 1))
  if [ "${SLURM_ARRAY_TASK_MIN:-0}" != 0 ] || [ "${SLURM_ARRAY_TASK_MAX:-$last}" != "$last" ]; then
    echo "sweep.sbatch: the array is ${SLURM_ARRAY_TASK_MIN:-?}-${SLURM_ARRAY_TASK_MAX:-?}" \
      "($SLURM_ARRAY_TASK_COUNT tasks), not 0-$last: set SHARDS to the shard count" >&2
    exit 2
  fi
  SHARDS=$SLURM_ARRAY_TASK_COUNT
fi
if [ "$SLURM_ARRAY_TASK_ID" -ge "$SHARDS" ]; then
  echo "sweep.sbatch: array index $SLURM_ARRAY_TASK_ID is not below the shard count $SHARDS" >&2
  exit 2
fi

mkdir -p "$OUT"
echo "gimbald sweep: shard $SLURM_ARRAY_TASK_ID/$SHARDS of $SPEC -> $OUT" \
  "($THREADS threads, on ${HOSTNAME:-unknown host})" >&2
# The shard is named explicitly (I/N) rather than left to SLURM_ARRAY_TASK_ID, so a re-run of
# one index with SHARDS set computes the right shard. The part file appears only when the
# shard is complete (written under a temporary name, then renamed): a task killed at its
# time limit leaves no part-I.parquet behind. Progress goes to stderr, i.e. to the --output
# file.
exec "$GIMBALD" sweep run "$SPEC" --out "$OUT" \
  --shard "${SLURM_ARRAY_TASK_ID}/${SHARDS}" --threads "$THREADS"
