# docs/cluster/sweep-job.yaml — a formlog sweep as a Kubernetes Indexed Job, then the merge.
#
# `completions` pods (the shard count N) each compute one shard: the pod with completion
# index i runs `formlog sweep --shard (i+1)/N` into its own directory on a shared volume.
# The merge Job below, applied once every shard succeeded, joins the shards into the
# results one machine would write, byte for byte (docs/SWEEP.md).
#
#     kubectl apply -f docs/cluster/sweep-job.yaml -l step=shards
#     kubectl wait --for=condition=complete job/formlog-sweep --timeout=2h
#     kubectl apply -f docs/cluster/sweep-job.yaml -l step=merge
#
# The image is any image with formlog on its PATH
# (built from this repository: cargo install --path cli --locked); the PersistentVolumeClaim
# `formlog-sweep` must be ReadWriteMany so every pod sees the shards.
# A pod that fails is retried (backoffLimitPerIndex, Kubernetes ≥ 1.29; on older clusters
# use backoffLimit) and keeps the points it had finished, as they are on the volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: formlog-sweep
  labels: {step: shards}
spec:
  completionMode: Indexed
  completions: 16            # N: the number of shards
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: formlog:latest
          resources:
            requests: {cpu: "4", memory: 512Mi}
            limits: {cpu: "4", memory: 1Gi}
          env:
            - name: N
              value: "16"    # keep equal to completions
            - name: RAYON_NUM_THREADS
              value: "4"     # the CPUs requested, not the node's
            - name: SWEEP_ARGS
              value: "--scenario paper-lab --vary controller.v0=1e-6:1e-2:log:13 --vary controller.t_max=1,2,5,10 --runs 100"
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -eu
              K=$((JOB_COMPLETION_INDEX + 1))
              exec formlog sweep $SWEEP_ARGS --shard "$K/$N" --out "/sweep/shard-$K"
          volumeMounts:
            - {name: sweep, mountPath: /sweep}
      volumes:
        - name: sweep
          persistentVolumeClaim: {claimName: formlog-sweep}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: formlog-sweep-merge
  labels: {step: merge}
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: formlog:latest
          command: ["/bin/sh", "-c"]
          args:
            - exec formlog sweep merge /sweep/shard-* --out /sweep/results
          volumeMounts:
            - {name: sweep, mountPath: /sweep}
      volumes:
        - name: sweep
          persistentVolumeClaim: {claimName: formlog-sweep}
