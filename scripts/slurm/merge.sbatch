#!/usr/bin/env bash
# The merge step after shards.sbatch (submit it with --dependency=afterok:<array job id>, as
# submit.sh does): writes into $OUT/merged what one `viewteach eval` / `viewteach rl` would have.
#SBATCH --job-name=viewteach-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=slurm-%x-%j.out
set -euo pipefail
: "${JOB:?set JOB=eval or JOB=rl}" "${OUT:?set OUT=the output folder}"
case "$JOB" in
  eval) exec viewteach merge "$OUT/parts" --out "$OUT/merged" ;;
  rl) exec viewteach merge "$OUT"/shards/* --out "$OUT/merged" ;;
  *) echo "merge.sbatch: JOB=$JOB is not eval or rl" >&2; exit 2 ;;
esac
