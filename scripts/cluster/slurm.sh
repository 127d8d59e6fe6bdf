#!/usr/bin/env bash
# A sharded `stride tune`, `threshold`, `regions` or `design` as Slurm job arrays.
#
# A sweep runs in stages (tune: the coarse grid, the fine grid around its best, the one-gain
# curves around the best of both; threshold: the deviation sweep, then its bisection), and each
# stage's points follow from the stages before. So this script submits one job array per stage,
# N tasks each (task K runs `--shard K/N`), each array waiting for the one before (afterok),
# then one job that merges every file into the result the unsharded command would print.
#
# Usage, from a login node with `stride` on PATH (or STRIDE=/path/to/stride):
#   SWEEP=tune N=16 OUT=$PWD/tune-run scripts/cluster/slurm.sh --model telescopic_biped --steps 2
#   SWEEP=threshold N=8 OUT=$PWD/thr-run scripts/cluster/slurm.sh --max 10% --step 0.25%
#   SWEEP=regions N=20 OUT=$PWD/regions-run scripts/cluster/slurm.sh --directions 100   (one stage)
# Everything after the script's name is passed to every shard unchanged (the shards of one
# sweep must agree on it: `stride merge` refuses files from different settings).
# OUT must be on a file system every node sees (and hold no spaces). The result: $OUT/result.json (and
# $OUT/result.txt, the table). CPUS (default 4) cores per task: rayon runs the task's points
# on them. PARTITION and TIME (default 1:00:00) are passed to sbatch if set.
#
# Not run by the tests; `bash -n scripts/cluster/slurm.sh` checks its syntax.
set -euo pipefail

SWEEP=${SWEEP:-tune}
N=${N:-16}
OUT=${OUT:-$PWD/stride-$SWEEP}
STRIDE=${STRIDE:-stride}
CPUS=${CPUS:-4}
TIME=${TIME:-1:00:00}

case "$SWEEP" in
  tune) STAGES=(coarse fine curves) ;;
  threshold) STAGES=(sweep refine) ;;
  regions) STAGES=(starts) ;;
  design) STAGES=(points) ;;
  *) echo "SWEEP is tune, threshold, regions or design (lqr-region is not shardable)" >&2; exit 2 ;;
esac

if [[ "${1:-}" == --task ]]; then
  # inside one array task: run shard K of stage $2, given every earlier stage's files
  stage=$2
  shift 2
  k=${SLURM_ARRAY_TASK_ID:?not inside a Slurm array task}
  previous=()
  for s in "${STAGES[@]}"; do
    [[ "$s" == "$stage" ]] && break
    previous+=("$OUT/$s".*.jsonl)
  done
  export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-$CPUS}
  exec "$STRIDE" "$SWEEP" "$@" --shard "$k/$N" --jsonl "$OUT/$stage.$k.jsonl" \
    ${previous[@]+--previous "${previous[@]}"}
fi

mkdir -p "$OUT/logs"
common=(--parsable --cpus-per-task="$CPUS" --time="$TIME" --output="$OUT/logs/%x-%A_%a.out")
[[ -n "${PARTITION:-}" ]] && common+=(--partition="$PARTITION")
export SWEEP N OUT STRIDE CPUS
after=()
for stage in "${STAGES[@]}"; do
  job=$(sbatch "${common[@]}" ${after[@]+"${after[@]}"} --job-name="stride-$SWEEP-$stage" \
    --array="0-$((N - 1))" "$0" --task "$stage" "$@")
  echo "stage $stage: job array $job ($N tasks)"
  after=(--dependency="afterok:$job")
done
quoted=$(printf '%q ' "$STRIDE")
merge=$(sbatch --parsable --time="$TIME" --output="$OUT/logs/%x-%j.out" ${after[@]+"${after[@]}"} \
  --job-name="stride-$SWEEP-merge" \
  --wrap="$quoted merge $OUT/*.jsonl --json > $OUT/result.json && $quoted merge $OUT/*.jsonl > $OUT/result.txt")
echo "merge: job $merge, writes $OUT/result.json and $OUT/result.txt"
