#!/usr/bin/env bash
# Submits N shards as a Slurm array and the merge after them:
#   JOB=eval MODEL=push.model OUT=runs/e GRID=... scripts/slurm/submit.sh 8
#   JOB=rl MODEL=push.model OUT=runs/r LEARNERS=16 RL_ARGS="--episodes 160" scripts/slurm/submit.sh 4
set -euo pipefail
N=${1:?usage: submit.sh N (the number of shards)}
here=$(dirname "$0")
jid=$(SHARDS=$N sbatch --parsable --array=0-$((N - 1)) --export=ALL,SHARDS="$N" "$here/shards.sbatch")
sbatch --dependency=afterok:"${jid%%;*}" --export=ALL "$here/merge.sbatch"
echo "submitted array job $jid ($N shards) and its merge"
