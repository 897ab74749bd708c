#!/usr/bin/env bash
# Parameter sweeps end to end, checked with tools nobody here wrote:
#   (a) deploy/kubernetes/sweep-job.yaml against the Kubernetes API schemas (PyPI
#       kubernetes-validate, offline, strict: unknown fields are errors), after checking that
#       the validator does reject broken copies of it; deploy/slurm/sweep.sbatch parsed by bash;
#   (b) the real gimbald binary running tests/sweep/basin.json as 1 shard and as 3 shards in 3
#       processes (one taking its index from JOB_COMPLETION_INDEX, one through the sbatch
#       script as I/N, one from SLURM_ARRAY_TASK_ID), merged, and the results read back with
#       pyarrow and pandas (tests/sweep/test_parquet.py);
#   (c) `sweep merge` refusing a directory with a shard missing or present twice.
#
#   bash scripts/sweep_check.sh            # all of it
#   bash scripts/sweep_check.sh --static   # (a) only: no binary needed
#
# Needs python3 and, for (b) and (c), the binary (cargo build --release --bin gimbald; found
# under $CARGO_TARGET_DIR or target/, or named by GIMBALD_BIN). Makes a venv with
# tests/sweep/requirements.txt on first use (and again when that file changes).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

STATIC_ONLY=0
case "${1:-}" in
  "") ;;
  --static) STATIC_ONLY=1 ;;
  *) echo "usage: $0 [--static]" >&2; exit 2 ;;
esac

VENV="${GIMBALD_SWEEP_VENV:-${TMPDIR:-/tmp}/gimbald-sweep-venv}"
if [ ! -x "$VENV/bin/python" ]; then python3 -m venv "$VENV"; fi
if ! cmp -s tests/sweep/requirements.txt "$VENV/.gimbald-requirements.txt"; then
  "$VENV/bin/pip" install -q --disable-pip-version-check -r tests/sweep/requirements.txt
  cp tests/sweep/requirements.txt "$VENV/.gimbald-requirements.txt"
fi
PY="$VENV/bin/python"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/gimbald-sweep.XXXXXX")
trap 'rm -rf "$WORK"' EXIT

MANIFEST=deploy/kubernetes/sweep-job.yaml
SBATCH=deploy/slurm/sweep.sbatch
SPEC=tests/sweep/basin.json
# The newest Kubernetes the pinned kubernetes-validate bundles schemas for, and the oldest
# release in which every Job field the manifest uses (backoffLimitPerIndex, podFailurePolicy)
# is generally available.
K8S_VERSIONS="1.37.0 1.33.0"

# 0 only when every document of the file passed strict validation for every version above.
# kubernetes-validate itself exits 0 with a WARN for a kind or apiVersion it has no schema for
# (so nothing of that document was checked): here that is a failure too, as is any document
# not reported as passed.
k8s_validate() {
  local file=$1 out rc=0 docs v
  docs=$("$PY" -c 'import sys, yaml; print(sum(1 for d in yaml.safe_load_all(open(sys.argv[1])) if d))' "$file")
  for v in $K8S_VERSIONS; do
    out=$("$VENV/bin/kubernetes-validate" --strict -k "$v" "$file" 2>&1) || rc=1
    printf '%s\n' "$out"
    if grep -qv '^INFO .* passed for resource ' <<<"$out"; then rc=1; fi
    if [ "$(grep -c ' passed for resource ' <<<"$out" || true)" != "$docs" ]; then rc=1; fi
  done
  return $rc
}

# A broken copy of the manifest (sed expression) must be rejected.
must_reject() {
  local what=$1 expr=$2 bad="$WORK/broken.yaml"
  sed "$expr" "$MANIFEST" >"$bad"
  if cmp -s "$MANIFEST" "$bad"; then
    echo "sweep_check: the edit for '$what' changed nothing in $MANIFEST (update this check)" >&2
    exit 1
  fi
  if k8s_validate "$bad" >"$WORK/broken.log" 2>&1; then
    echo "sweep_check: the validator accepted a manifest with $what:" >&2
    cat "$WORK/broken.log" >&2
    exit 1
  fi
  echo "rejected, as it should be: $what: $(grep -v '^INFO' "$WORK/broken.log" | head -1)"
}

echo "-- the validator rejects broken manifests (strict, Kubernetes $K8S_VERSIONS)"
must_reject "a misspelt field (readOnlyRootFileSystem)" 's/readOnlyRootFilesystem: true/readOnlyRootFileSystem: true/'
must_reject "a field of the wrong type (completions: \"eight\")" 's/^  completions: 8$/  completions: "eight"/'
must_reject "an unknown apiVersion (batch/v2)" '0,/^apiVersion: batch\/v1$/s//apiVersion: batch\/v2/'

echo "-- $MANIFEST against the Kubernetes API schemas"
k8s_validate "$MANIFEST"

echo "-- $MANIFEST: what the schemas do not say (enums, the shard count, mounts, the spec)"
"$PY" - "$MANIFEST" "$SPEC" <<'EOF'
import json, sys, yaml

docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d]
by = {(d["kind"], d["metadata"]["name"]): d for d in docs}
errors = []
def check(cond, msg):
    if not cond:
        errors.append(msg)

cm = by[("ConfigMap", "gimbald-sweep-spec")]
spec = json.loads(cm["data"]["sweep.json"])
basin = json.load(open(sys.argv[2]))
for key in ("base", "combine", "duration"):
    check(spec.get(key) == basin.get(key), f"the ConfigMap's spec differs from {sys.argv[2]} in {key}")
check([a["path"] for a in spec["axes"]] == [a["path"] for a in basin["axes"]], "the ConfigMap's spec has other axes")
pvc = by[("PersistentVolumeClaim", "gimbald-sweep-results")]
check("ReadWriteMany" in pvc["spec"]["accessModes"], "the results claim must be ReadWriteMany")

def pod_checks(job_name, subcommand):
    job = by[("Job", job_name)]["spec"]
    pod = job["template"]["spec"]
    check(pod.get("restartPolicy") == "Never", f"{job_name}: restartPolicy must be Never")
    (c,) = pod["containers"]
    sc = c.get("securityContext", {})
    psc = pod.get("securityContext", {})
    check(sc.get("readOnlyRootFilesystem") is True, f"{job_name}: readOnlyRootFilesystem")
    check(sc.get("allowPrivilegeEscalation") is False, f"{job_name}: allowPrivilegeEscalation")
    for ctx in (sc, psc):
        check(ctx.get("runAsNonRoot") is True and ctx.get("runAsUser") == 10001, f"{job_name}: run as 10001, non-root")
    res = c["resources"]
    check(res["requests"] == res["limits"], f"{job_name}: requests should equal limits")
    mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
    vols = {v["name"]: v for v in pod["volumes"]}
    check(set(mounts) <= set(vols), f"{job_name}: a mount without a volume")
    claim = [n for n, v in vols.items() if v.get("persistentVolumeClaim", {}).get("claimName") == "gimbald-sweep-results"]
    check(len(claim) == 1 and claim[0] in mounts, f"{job_name}: the results claim is not mounted")
    args = c["args"]
    check(args[:2] == ["sweep", subcommand], f"{job_name}: args {args}")
    return job, pod, c, args, mounts, vols, claim[0] if claim else None

job, pod, c, args, mounts, vols, results = pod_checks("gimbald-sweep", "run")
check(job.get("completionMode") == "Indexed", "the sweep Job must be Indexed")
check(job.get("parallelism", 1) <= job["completions"], "parallelism above completions")
check("backoffLimitPerIndex" in job or "backoffLimit" in job, "no retry limit")
check(c["resources"]["limits"] == {"cpu": "2", "memory": "1Gi"}, f"limits {c['resources']['limits']}")
i = args.index("--shard")
check(args[i + 1] == str(job["completions"]), f"--shard {args[i + 1]} but completions {job['completions']}")
check(args[args.index("--out") + 1] == mounts.get(results), "--out is not the results mount")
spec_mount = [n for n, v in vols.items() if v.get("configMap", {}).get("name") == "gimbald-sweep-spec"]
check(len(spec_mount) == 1 and args[2] == f"{mounts.get(spec_mount[0])}/sweep.json", f"spec path {args[2]}")

mjob, _, mc, margs, mmounts, _, mresults = pod_checks("gimbald-sweep-merge", "merge")
check(mjob.get("suspend") is True, "the merge Job should be created suspended")
check(margs[2] == mmounts.get(mresults), "merge must read the results mount")
out = margs[margs.index("--out") + 1]
check(not out.rsplit("/", 1)[-1].startswith("part-"), "the merged file must not look like a part file")

if errors:
    sys.exit("sweep-job.yaml: " + "; ".join(errors))
print(f"ok: {len(docs)} documents; Indexed Job of {job['completions']} shards; merge Job suspended")
EOF

echo "-- $SBATCH parses (bash -n)"
bash -n "$SBATCH"
grep -q '^#SBATCH --array=0-' "$SBATCH"
echo ok

if [ "$STATIC_ONLY" = 1 ]; then exit 0; fi

BIN="${GIMBALD_BIN:-${CARGO_TARGET_DIR:-target}/release/gimbald}"
if [ ! -x "$BIN" ]; then
  echo "sweep_check.sh: no gimbald binary at $BIN (cargo build --release --bin gimbald)" >&2
  exit 2
fi
case "$BIN" in /*) ;; *) BIN="$ROOT/$BIN" ;; esac
# Every run starts from an environment without the variables a shard index may come from,
# whatever the calling shell has.
CLEAN=(env -u JOB_COMPLETION_INDEX -u SLURM_ARRAY_TASK_ID -u SLURM_ARRAY_TASK_COUNT
  -u SLURM_ARRAY_TASK_MIN -u SLURM_ARRAY_TASK_MAX -u SLURM_ARRAY_JOB_ID -u SLURM_CPUS_PER_TASK
  -u SLURM_SUBMIT_DIR -u SHARDS -u OUT -u SPEC -u GIMBALD)

show_log() { echo "--- $1" >&2; tail -40 "$1" >&2; }
# The part files a run left, by name: a complete run leaves its part file and nothing else.
parts_in() { (cd "$1" && ls -A | tr '\n' ' ' | sed 's/ $//'); }

echo "-- $SPEC as 1 shard (no --shard)"
mkdir -p "$WORK/one"
"${CLEAN[@]}" timeout 600 "$BIN" sweep run "$SPEC" --out "$WORK/one" --threads 2 2>"$WORK/one.log" \
  || { show_log "$WORK/one.log"; exit 1; }
[ "$(parts_in "$WORK/one")" = "part-0.parquet" ] \
  || { echo "expected part-0.parquet alone in the output, found: $(parts_in "$WORK/one")" >&2; exit 1; }

echo "-- $SPEC as 3 shards, 3 processes at once"
mkdir -p "$WORK/parts"
# shard 0: index from JOB_COMPLETION_INDEX (Kubernetes Indexed Job), only N on the command line
"${CLEAN[@]}" JOB_COMPLETION_INDEX=0 timeout 600 "$BIN" sweep run "$SPEC" --out "$WORK/parts" \
  --shard 3 --threads 1 2>"$WORK/shard0.log" &
P0=$!
# shard 1: through the Slurm script, as an array task would run it (--shard 1/3)
"${CLEAN[@]}" SLURM_ARRAY_TASK_ID=1 SLURM_ARRAY_TASK_COUNT=3 SLURM_ARRAY_TASK_MIN=0 \
  SLURM_ARRAY_TASK_MAX=2 SLURM_ARRAY_JOB_ID=check SLURM_CPUS_PER_TASK=1 SLURM_SUBMIT_DIR="$WORK" SPEC="$ROOT/$SPEC" OUT="$WORK/parts" \
  GIMBALD="$BIN" timeout 600 bash "$SBATCH" 2>"$WORK/shard1.log" &
P1=$!
# shard 2: index from SLURM_ARRAY_TASK_ID, only N on the command line
"${CLEAN[@]}" SLURM_ARRAY_TASK_ID=2 timeout 600 "$BIN" sweep run "$SPEC" --out "$WORK/parts" \
  --shard 3 --threads 1 2>"$WORK/shard2.log" &
P2=$!
failed=0
for i in 0 1 2; do
  pid_var="P$i"
  if ! wait "${!pid_var}"; then
    echo "shard $i failed" >&2
    show_log "$WORK/shard$i.log"
    failed=1
  fi
done
[ "$failed" = 0 ] || exit 1
[ "$(parts_in "$WORK/parts")" = "part-0.parquet part-1.parquet part-2.parquet" ] \
  || { echo "expected part-0..2.parquet alone in the output, found: $(parts_in "$WORK/parts")" >&2; exit 1; }
echo "ok: $(parts_in "$WORK/parts")"

echo "-- merge (Parquet, and CSV)"
"$BIN" sweep merge "$WORK/one" --out "$WORK/one.parquet" 2>"$WORK/merge.log" || { show_log "$WORK/merge.log"; exit 1; }
"$BIN" sweep merge "$WORK/parts" --out "$WORK/sharded.parquet" 2>"$WORK/merge.log" || { show_log "$WORK/merge.log"; exit 1; }
"$BIN" sweep merge "$WORK/parts" --out "$WORK/sharded.csv" --format csv 2>"$WORK/merge.log" \
  || { show_log "$WORK/merge.log"; exit 1; }
"$BIN" sweep merge "$WORK/parts" --out "$WORK/sharded-explicit.parquet" --format parquet 2>"$WORK/merge.log" \
  || { show_log "$WORK/merge.log"; exit 1; }
cmp -s "$WORK/sharded.parquet" "$WORK/sharded-explicit.parquet" \
  || { echo "merge --format parquet wrote another file than merge without --format" >&2; exit 1; }
[ "$(parts_in "$WORK/parts")" = "part-0.parquet part-1.parquet part-2.parquet" ] \
  || { echo "merge changed its input directory: $(parts_in "$WORK/parts")" >&2; exit 1; }

echo "-- the merged tables read with pyarrow and pandas"
SWEEP_SPEC="$ROOT/$SPEC" SWEEP_ONE="$WORK/one.parquet" SWEEP_SHARDED="$WORK/sharded.parquet" \
  SWEEP_PARTS="$WORK/parts" SWEEP_CSV="$WORK/sharded.csv" \
  "$PY" -m pytest -p no:cacheprovider -q -rA tests/sweep/test_parquet.py

echo "-- merge refuses incomplete or inconsistent part directories"
# $1 what, $2 the directory, $3 an extended regex of the shard numbers the message may name
merge_must_fail() {
  local what=$1 dir=$2 shards=$3 out="$WORK/refused.parquet" rc=0
  rm -f "$out"
  "$BIN" sweep merge "$dir" --out "$out" >"$WORK/refused.log" 2>&1 || rc=$?
  if [ "$rc" = 0 ]; then
    echo "sweep_check: merge accepted a directory with $what" >&2
    show_log "$WORK/refused.log"
    exit 1
  fi
  if ! grep -qi 'shard' "$WORK/refused.log" || ! grep -qE "(^|[^0-9])($shards)([^0-9]|$)" "$WORK/refused.log"; then
    echo "sweep_check: merge refused $what (exit $rc) but its message names no shard ($shards):" >&2
    show_log "$WORK/refused.log"
    exit 1
  fi
  if [ -e "$out" ]; then
    echo "sweep_check: merge refused $what but left $out behind" >&2
    exit 1
  fi
  echo "refused, as it should be: $what (exit $rc): $(tr '\n' ' ' <"$WORK/refused.log" | cut -c1-200)"
}
fresh_copy() { rm -rf "$WORK/bad"; cp -r "$WORK/parts" "$WORK/bad"; }

fresh_copy
rm "$WORK/bad/part-1.parquet"
merge_must_fail "shard 1 missing (part-1.parquet deleted)" "$WORK/bad" "1"

fresh_copy
cp "$WORK/bad/part-2.parquet" "$WORK/bad/part-3.parquet"
merge_must_fail "shard 2 twice (part-2.parquet copied to part-3.parquet)" "$WORK/bad" "2|3"

fresh_copy
cp "$WORK/bad/part-1.parquet" "$WORK/bad/part-2.parquet"
merge_must_fail "shard 1 twice and shard 2 missing (part-1.parquet copied over part-2.parquet)" "$WORK/bad" "1|2"

fresh_copy
cp "$WORK/one/part-0.parquet" "$WORK/bad/part-0.parquet"
merge_must_fail "parts of runs with different shard counts (0/1 beside 1/3 and 2/3)" "$WORK/bad" "0|1|2|3"

echo "-- run refuses --shard N without an index in the environment"
mkdir -p "$WORK/noindex"
if "${CLEAN[@]}" "$BIN" sweep run "$SPEC" --out "$WORK/noindex" --shard 3 >"$WORK/noindex.log" 2>&1; then
  echo "sweep_check: sweep run --shard 3 ran with neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID set" >&2
  exit 1
fi
[ -z "$(parts_in "$WORK/noindex")" ] || { echo "it left $(parts_in "$WORK/noindex")" >&2; exit 1; }
echo "refused, as it should be: $(tr '\n' ' ' <"$WORK/noindex.log" | cut -c1-200)"

echo "sweep_check: all checks passed"
