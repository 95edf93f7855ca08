#!/usr/bin/env bash
# One shard of a viewteach eval or rl per Slurm array task (issue 19). Submit with submit.sh,
# or by hand:
#   JOB=eval MODEL=push.model OUT=runs/e GRID=-0.1:0.1:100,-0.1:0.1:100 \
#     sbatch --array=0-7 scripts/slurm/shards.sbatch
#   JOB=rl MODEL=push.model OUT=runs/r LEARNERS=16 RL_ARGS="--episodes 160 --seed 1" \
#     sbatch --array=0-3 scripts/slurm/shards.sbatch
# then merge.sbatch (afterok). Shard I of N is the array task I of N; a task that is rerun
# (requeued, or resubmitted with --array=I) replaces its part. Needs `viewteach` on PATH
# (`cargo install --path .`) and, for rl, the model's demonstrations at the recorded paths or
# --demos in RL_ARGS.
#SBATCH --job-name=viewteach-shard
#SBATCH --cpus-per-task=2
#SBATCH --output=slurm-%x-%A_%a.out
set -euo pipefail
: "${JOB:?set JOB=eval or JOB=rl}" "${MODEL:?set MODEL=the model file}" "${OUT:?set OUT=the output folder}"
I=${SLURM_ARRAY_TASK_ID:?run as a Slurm array task (sbatch --array=0-N-1)}
N=${SHARDS:-${SLURM_ARRAY_TASK_COUNT:?set SHARDS=N}}
T=${SLURM_CPUS_PER_TASK:-1}
case "$JOB" in
  eval)
    # All parts in one folder: each is its own file eval-part-I-of-N.json.
    # shellcheck disable=SC2086
    exec viewteach --threads "$T" eval "$MODEL" ${GRID:+"--grid=$GRID"} ${EVAL_ARGS:-} --shard "$I/$N" --out "$OUT/parts"
    ;;
  rl)
    # One folder per shard: learner-K.* are named by the run's learner index K.
    # shellcheck disable=SC2086
    exec viewteach --threads "$T" rl "$MODEL" --learners "${LEARNERS:-16}" ${RL_ARGS:-} --shard "$I/$N" --out "$OUT/shards/$I"
    ;;
  *)
    echo "shards.sbatch: JOB=$JOB is not eval or rl" >&2
    exit 2
    ;;
esac
