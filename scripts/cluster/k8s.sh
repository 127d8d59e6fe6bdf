#!/usr/bin/env bash
# A sharded `stride tune`, `threshold`, `regions` or `design` as Kubernetes indexed Jobs
# (scripts/cluster/k8s-job.yaml): one Job of N pods per stage of the sweep, each applied once
# the one before has completed (a stage's points follow from the stages before it), then a
# last pod that runs `stride merge` and prints what the unsharded command would.
#
# Usage, with kubectl pointed at the cluster and envsubst installed:
#   SWEEP=tune N=32 IMAGE=registry.example/stride:latest CLAIM=stride-results \
#     scripts/cluster/k8s.sh --model telescopic_biped --steps 2
# Everything after the script's name is passed to every shard unchanged (one sweep's shards
# must agree on their settings; words are split on spaces, so quote nothing inside them).
# CLAIM names a ReadWriteMany PersistentVolumeClaim, mounted at OUT (default /results) in every
# pod. CPUS (default 2) cores per pod; PARALLELISM (default N) pods at a time.
#
# Not run by the tests; `bash -n scripts/cluster/k8s.sh` checks its syntax.
set -euo pipefail

export SWEEP=${SWEEP:-tune}
export N=${N:-16}
export PARALLELISM=${PARALLELISM:-$N}
export IMAGE=${IMAGE:?set IMAGE to an image with stride on PATH}
export CLAIM=${CLAIM:?set CLAIM to a ReadWriteMany PersistentVolumeClaim}
export OUT=${OUT:-/results}
export CPUS=${CPUS:-2}
export ARGS="$*"
here=$(dirname "$0")

case "$SWEEP" in
  tune) STAGES=(coarse fine curves) ;;
  threshold) STAGES=(sweep refine) ;;
  regions) STAGES=(starts) ;;
  design) STAGES=(points) ;;
  *) echo "SWEEP is tune, threshold, regions or design (lqr-region is not shardable)" >&2; exit 2 ;;
esac

fields='${SWEEP} ${STAGE} ${N} ${PARALLELISM} ${IMAGE} ${ARGS} ${OUT} ${PREVIOUS} ${CPUS} ${CLAIM}'
PREVIOUS=""
for stage in "${STAGES[@]}"; do
  export STAGE=$stage PREVIOUS
  kubectl delete job "stride-$SWEEP-$stage" --ignore-not-found
  envsubst "$fields" < "$here/k8s-job.yaml" | kubectl apply -f -
  echo "stage $stage: Job stride-$SWEEP-$stage ($N pods)"
  kubectl wait --for=condition=complete --timeout=24h "job/stride-$SWEEP-$stage"
  # the next stage's pods read every file so far (the shell in the pod expands the globs)
  PREVIOUS="${PREVIOUS:---previous} $OUT/$stage.*.jsonl"
done

kubectl delete pod "stride-$SWEEP-merge" --ignore-not-found
kubectl run "stride-$SWEEP-merge" --image="$IMAGE" --restart=Never --attach --rm --quiet \
  --overrides="{\"spec\": {\"volumes\": [{\"name\": \"results\", \"persistentVolumeClaim\": {\"claimName\": \"$CLAIM\"}}],
    \"containers\": [{\"name\": \"merge\", \"image\": \"$IMAGE\", \"command\": [\"/bin/sh\", \"-c\", \"stride merge $OUT/*.jsonl --json\"],
    \"volumeMounts\": [{\"name\": \"results\", \"mountPath\": \"$OUT\"}]}]}}"
