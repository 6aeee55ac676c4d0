# docs/cluster/sweep-job.yaml — a formlog sweep as a Kubernetes Indexed Job, then the merge.
#
# `completions` pods (the shard count N) each compute one shard: the pod with completion
# index i runs `formlog sweep --shard (i+1)/N` into its own directory on a shared volume.
# The merge Job below, applied once every shard succeeded, joins the shards into the
# results one machine would write, byte for byte (docs/SWEEP.md).
#
#     kubectl apply -f docs/cluster/sweep-job.yaml -l step=shards
#     # (bash) Until the Job is Complete or Failed, at most 2 h: `kubectl wait` for one
#     # condition alone would wait out its timeout on a failed Job. The merge only if Complete.
#     kubectl wait --for=condition=complete job/formlog-sweep --timeout=2h & ok=$!
#     kubectl wait --for=condition=failed job/formlog-sweep --timeout=2h & failed=$!
#     wait -n; kill $ok $failed 2>/dev/null
#     wait $ok && kubectl apply -f docs/cluster/sweep-job.yaml -l step=merge
#
# The image is any image with formlog on its PATH (built from this repository: cargo
# install --path cli --locked --profile dist); `imagePullPolicy: IfNotPresent` uses an
# image built or loaded on the nodes (kind load, minikube image load) under that tag
# instead of pulling it. The PersistentVolumeClaim `formlog-sweep` must be ReadWriteMany so
# every pod sees the shards. One CPU per pod fits any node; on larger nodes raise the
# requests, the limits and RAYON_NUM_THREADS together.
# A pod that fails is retried (backoffLimitPerIndex, Kubernetes ≥ 1.29; on older clusters
# use backoffLimit) and keeps the points it had finished, as they are on the volume; an
# index that fails every retry fails the Job, which ends the wait above with exit 1. To
# redo it, delete the Job (`kubectl delete job formlog-sweep`) and apply the shards again:
# the finished shards are read back from the volume, not recomputed.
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
          imagePullPolicy: IfNotPresent
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "1", memory: 1Gi}
          env:
            - name: N
              value: "16"    # keep equal to completions
            - name: RAYON_NUM_THREADS
              value: "1"     # the CPUs requested, not the node's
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
          imagePullPolicy: IfNotPresent
          command: ["/bin/sh", "-c"]
          args:
            - exec formlog sweep merge /sweep/shard-* --out /sweep/results
          volumeMounts:
            - {name: sweep, mountPath: /sweep}
      volumes:
        - name: sweep
          persistentVolumeClaim: {claimName: formlog-sweep}
