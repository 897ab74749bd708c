# A parameter sweep of gimbald on Kubernetes: 8 pods each compute one shard of the sweep and
# write it to a shared volume, then one more pod merges the shards into a single table.
#
#   kubectl apply -f deploy/kubernetes/sweep-job.yaml            # add -n NAMESPACE as needed
#   kubectl wait --for=condition=complete --timeout=2h job/gimbald-sweep
#   kubectl patch job gimbald-sweep-merge --type=merge -p '{"spec":{"suspend":false}}'
#   kubectl wait --for=condition=complete --timeout=30m job/gimbald-sweep-merge
#   kubectl logs job/gimbald-sweep-merge
#
# (`kubectl wait --for=condition=complete` keeps waiting if the Job fails instead: watch
# `kubectl get job gimbald-sweep` or also wait for condition=failed in a second shell.)
# The merged table is /results/sweep.parquet on the volume; copy it out with a pod that
# mounts the claim (kubectl cp needs a tar in the container, and the gimbald image has none),
# or read it where the storage is exported.
#
# Four objects, in the order they are needed:
#   1. ConfigMap gimbald-sweep-spec: the sweep spec, mounted read-only at /spec.
#   2. PersistentVolumeClaim gimbald-sweep-results: one volume all pods write to (/results).
#   3. Job gimbald-sweep: the indexed job, 8 shards at once.
#   4. Job gimbald-sweep-merge: created suspended; unsuspend it once the sweep is complete.
#
# Replace the image with the one you built from docker/Dockerfile and pushed
# (docker build -f docker/Dockerfile -t REGISTRY/gimbald:TAG .). The shard count appears in
# two places in the sweep Job, completions/parallelism and the `--shard` argument: they must
# be equal. The results do not depend on it (the partition is deterministic and a run's row is
# the same whatever the count), so change both together to fit the cluster.
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: gimbald-sweep-spec
  labels:
    app.kubernetes.io/name: gimbald
    app.kubernetes.io/component: sweep
data:
  # The example spec of tests/sweep/basin.json at a finer grid: 100 x 100 initial angles of
  # the augmented PD controller (10,000 runs of 30 s simulated time each; docs/sweeps/basin-map.json). A changed spec
  # gets a new spec_sha256 in the Parquet metadata, so parts of different specs cannot be
  # merged by mistake; delete the old part files from the volume before running a new spec.
  sweep.json: |
    {
      "name": "augmented PD basin map (example)",
      "base": {
        "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
        "integrator": {"method": "rk4", "dt": 0.01},
        "controller": {"type": "augmented_pd", "k": 4, "kd": [4, 4]},
        "reference": {"type": "setpoint", "theta": 0, "phi": 0}
      },
      "axes": [
        {"path": "initial.theta", "linspace": {"start": 0, "stop": 6.283185307179586, "num": 100, "endpoint": false}},
        {"path": "initial.phi", "linspace": {"start": 0, "stop": 6.283185307179586, "num": 100, "endpoint": false}}
      ],
      "combine": {"rule": "product"},
      "duration": 30
    }
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: gimbald-sweep-results
  labels:
    app.kubernetes.io/name: gimbald
    app.kubernetes.io/component: sweep
spec:
  # Every shard's pod mounts this volume at the same time, possibly on different nodes, so it
  # must be ReadWriteMany (NFS, CephFS, EFS, Filestore, Azure Files, ...). With a
  # ReadWriteOnce volume the pods would all have to land on one node.
  accessModes: ["ReadWriteMany"]
  # Uncomment and name a storage class that provides ReadWriteMany if the cluster's default
  # does not.
  # storageClassName: nfs-client
  resources:
    requests:
      # A row is a few hundred bytes: 10,000 runs are a few MiB. Size it for the largest sweep.
      storage: 1Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: gimbald-sweep
  labels:
    app.kubernetes.io/name: gimbald
    app.kubernetes.io/component: sweep
spec:
  # Indexed: Kubernetes gives each pod a completion index 0..completions-1 in the environment
  # variable JOB_COMPLETION_INDEX (and the annotation batch.kubernetes.io/job-completion-index).
  # `--shard 8` below reads the index from there, so the pod computes shard INDEX of 8 and
  # writes /results/part-INDEX.parquet. The Job is complete when every index has succeeded
  # once.
  completionMode: Indexed
  completions: 8
  # All 8 shards at once; lower it to run fewer pods at a time on a small cluster (the
  # remaining indexes start as pods finish).
  parallelism: 8
  # Retries count per index: a shard whose pod fails is retried up to 2 more times without
  # using up the other shards' retries. An index that still fails is marked failed, the
  # others still run, and the Job ends Failed; the merge step would then report the missing
  # shard. (backoffLimitPerIndex needs completionMode Indexed and restartPolicy Never.)
  backoffLimitPerIndex: 2
  # A pod removed by the cluster (preemption, node drain, eviction) is not the program's
  # fault: it is retried without counting against the shard's retries. A pod that crashes
  # leaves no part file (each one is written under a temporary name and renamed when
  # complete), so a retry starts from nothing.
  podFailurePolicy:
    rules:
      - action: Ignore
        onPodConditions:
          - type: DisruptionTarget
            status: "True"
  # Keep the finished Job and its pods' logs for a week, then let Kubernetes delete them (the
  # results on the volume stay).
  ttlSecondsAfterFinished: 604800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gimbald
        app.kubernetes.io/component: sweep
    spec:
      # Never: a failed container means a new pod (a fresh retry counted per index), not a
      # restart inside the same pod.
      restartPolicy: Never
      # The pod runs as the image's own user (uid 10001, see docker/Dockerfile), never as root.
      # fsGroup makes the volumes group-writable for that user where the volume type supports
      # it; an NFS export ignores fsGroup and must itself be writable by uid 10001 (or by a
      # group listed in supplementalGroups).
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: sweep
          image: ghcr.io/gimbald/gimbald:0.1.0
          imagePullPolicy: IfNotPresent
          # The image's ENTRYPOINT is /usr/local/bin/gimbald, so args are the subcommand and
          # its flags. The thread count follows the CLI's default; to pin it to the CPU limit
          # add "--threads", "2".
          args: ["sweep", "run", "/spec/sweep.json", "--out", "/results", "--shard", "8"]
          env:
            # Scratch space, if anything needs it, is the emptyDir below: the root
            # filesystem is read-only.
            - name: TMPDIR
              value: /tmp
          # Requests equal to limits: each shard gets 2 whole CPUs and 1 GiB, and the pod is in
          # the Guaranteed QoS class (last to be evicted under memory pressure). Raise the
          # memory if a shard of a large sweep needs more (an out-of-memory kill shows as
          # OOMKilled in `kubectl describe pod` and is retried like any other failure).
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 1Gi
          # Nothing is written inside the container except /results and /tmp (both mounted
          # below); no privileges, no Linux capabilities.
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: spec
              mountPath: /spec
              readOnly: true
            - name: results
              mountPath: /results
            - name: tmp
              mountPath: /tmp
      volumes:
        # The ConfigMap's key sweep.json appears as the file /spec/sweep.json.
        - name: spec
          configMap:
            name: gimbald-sweep-spec
        - name: results
          persistentVolumeClaim:
            claimName: gimbald-sweep-results
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
---
# The merge step: one pod that checks every shard 0..7 is on the volume exactly once and
# writes all rows, sorted by run index, to /results/sweep.parquet (exiting non-zero, with a
# message naming the missing or duplicated shard, otherwise). It is created suspended so that
# applying this file does not start it before the shards exist; unsuspend it when the sweep
# Job is complete (see the commands at the top). For a CSV instead, change the output name
# and add "--format", "csv".
apiVersion: batch/v1
kind: Job
metadata:
  name: gimbald-sweep-merge
  labels:
    app.kubernetes.io/name: gimbald
    app.kubernetes.io/component: sweep-merge
spec:
  suspend: true
  completions: 1
  parallelism: 1
  # A merge that reports a missing shard will report it again: retry only once (for a pod
  # lost with its node, say).
  backoffLimit: 1
  ttlSecondsAfterFinished: 604800
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gimbald
        app.kubernetes.io/component: sweep-merge
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: merge
          image: ghcr.io/gimbald/gimbald:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["sweep", "merge", "/results", "--out", "/results/sweep.parquet"]
          env:
            - name: TMPDIR
              value: /tmp
          # Raise the memory for sweeps of millions of runs (the merged table is the whole
          # sweep). The merge reads every *.parquet file in /results except its own output,
          # so keep no other Parquet files there (a merged file of an earlier run, say).
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: results
              mountPath: /results
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: gimbald-sweep-results
        - name: tmp
          emptyDir:
            sizeLimit: 64Mi
