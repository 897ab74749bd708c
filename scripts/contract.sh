#!/usr/bin/env bash
# The contract run: start the release binary on a free loopback port, run schemathesis 4 with
# every check and a fixed seed against its OpenAPI document (settings in schemathesis.toml),
# then generate a Python client from api/openapi.json and drive the server with it, and read
# /metrics with Prometheus's Python parser.
# Usage: scripts/contract.sh [EXAMPLES_PER_OPERATION]   (default 100; ~5,000 cases in all)
set -euo pipefail
cd "$(dirname "$0")/.."
N="${1:-100}"
BIN="${CARGO_TARGET_DIR:-target}/release/gimbald"
VENV="${TMPDIR:-/tmp}/gimbald-contract-venv"
[ -x "$BIN" ] || cargo build --release --locked --bin gimbald
if [ ! -x "$VENV/bin/schemathesis" ] || [ ! -x "$VENV/bin/openapi-python-client" ] \
  || ! "$VENV/bin/python" -c 'import prometheus_client' 2>/dev/null; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q schemathesis openapi-python-client prometheus_client
fi
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
LOG="${TMPDIR:-/tmp}/gimbald-contract.log"
# On the durable default store (a throwaway data directory), so every case goes through the
# journal as it does in production.
DATA=$(mktemp -d)
# The fuzzer starts sessions at rate "max" by the dozen on a 2-core machine, which is exactly
# when run admission answers 503 `overloaded` (tests/api/admission.rs checks that); here it
# admits every run so that schemathesis judges the API, not how busy the machine is. Its
# sweeps are kept to 10,000 output intervals each (the token is an admin's, which no quota
# limits): hundreds of fuzzed sweeps would otherwise keep both cores busy for the rest of the
# run and slow every request it judges (a download racing a running session's ring buffer
# then ends early, by design).
"$BIN" --listen "127.0.0.1:$PORT" --max-sessions 100000 --data-dir "$DATA" \
  --run-admission-load 1 --sweep-max-steps 10000 >"$LOG" 2>&1 &
SERVER=$!
trap 'kill "$SERVER" 2>/dev/null || true; rm -rf "$DATA"' EXIT
if python3 - "$PORT" <<'PY'
import sys, time, urllib.request
for _ in range(100):
    try:
        urllib.request.urlopen(f"http://127.0.0.1:{sys.argv[1]}/healthz", timeout=1)
        break
    except OSError:
        time.sleep(0.1)
else:
    sys.exit("gimbald did not start")
PY
then :; else cat "$LOG"; exit 1; fi

# Authentication on, as deployed: the first start wrote an admin token to the data directory.
TOKEN=$(cat "$DATA/admin-token")
"$VENV/bin/schemathesis" run "http://127.0.0.1:$PORT/openapi.json" --checks all -n "$N" --seed 1 \
  --request-timeout 30 --no-color -H "Authorization: Bearer $TOKEN"

OUT=$(mktemp -d)
"$VENV/bin/openapi-python-client" generate --path api/openapi.json --output-path "$OUT/client" \
  --meta none >/dev/null
PYTHONPATH="$OUT" GIMBALD_TOKEN="$TOKEN" "$VENV/bin/python" scripts/generated_client.py \
  "http://127.0.0.1:$PORT" "$OUT/client"
"$VENV/bin/python" scripts/metrics_check.py "http://127.0.0.1:$PORT" "$TOKEN"
