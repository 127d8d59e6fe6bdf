# One stage of a sharded stride sweep as a Kubernetes indexed Job: N pods, pod K runs
# `stride $SWEEP ... --shard K/N` (K = its completion index) and writes $OUT/$STAGE.K.jsonl
# on a volume every pod mounts. scripts/cluster/k8s.sh fills the ${...} fields with envsubst
# and applies one Job per stage, in order; read it first.
apiVersion: batch/v1
kind: Job
metadata:
  name: stride-${SWEEP}-${STAGE}
  labels:
    app: stride
    sweep: ${SWEEP}
spec:
  completionMode: Indexed
  completions: ${N}
  parallelism: ${PARALLELISM}
  backoffLimitPerIndex: 2
  template:
    metadata:
      labels:
        app: stride
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          # any image with `stride` on PATH (e.g. a Rust image that ran `cargo install --path .`)
          image: ${IMAGE}
          command: ["/bin/sh", "-c"]
          args:
            - >-
              previous="${PREVIOUS}";
              exec stride ${SWEEP} ${ARGS}
              --shard "$JOB_COMPLETION_INDEX/${N}"
              --jsonl "${OUT}/${STAGE}.$JOB_COMPLETION_INDEX.jsonl"
              $previous
          env:
            # rayon runs the pod's points on the cores it was given
            - name: RAYON_NUM_THREADS
              value: "${CPUS}"
          resources:
            requests:
              cpu: "${CPUS}"
            limits:
              cpu: "${CPUS}"
          volumeMounts:
            - name: results
              mountPath: ${OUT}
      volumes:
        - name: results
          persistentVolumeClaim:
            # a ReadWriteMany claim, so that every pod writes to the same folder
            claimName: ${CLAIM}
