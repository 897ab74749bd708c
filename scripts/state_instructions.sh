#!/usr/bin/env bash
# User-space instructions per GET /v1/sessions/{id}/state, counted by valgrind's callgrind, for
# gimbald as deployed (authentication on with a tenant token, metrics, JSON access log to a file,
# the durable store) and for the minimal axum handler (examples/baseline, the same bytes
# pre-serialized). Unlike requests/s this does not move with the machine's load, so it compares
# two builds on a busy machine; it leaves out the kernel's share (the same system calls in both)
# and, as valgrind has no SHA extensions, counts the token's SHA-256 in software (~7k).
# Usage: scripts/state_instructions.sh [SECONDS]   (needs valgrind and wrk)
# GIMBALD_BIN=path counts that gimbald binary instead of building one (for a before/after).
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-10}
cargo build --release -q --bin gimbald --example baseline
BIN=${GIMBALD_BIN:-target/release/gimbald}
tmp=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$tmp"
}
trap cleanup EXIT

wait_for() { # URL [HEADER]
    for _ in $(seq 1 600); do
        curl -fs ${2:+-H "$2"} "$1" >/dev/null 2>&1 && return 0
        sleep 0.2
    done
    echo "no answer from $1" >&2
    exit 1
}

# Warm up, zero the counters, count SECS seconds of wrk (one thread, 4 connections), dump;
# prints instructions per request.
count() { # PID URL [TOKEN]
    local auth=${3:+Authorization: Bearer $3}
    wrk -t1 -c4 -d3s ${3:+-H "$auth"} "$2" >/dev/null
    callgrind_control --zero "$1" >/dev/null 2>&1
    local n
    n=$(wrk -t1 -c4 -d"${SECS}s" ${3:+-H "$auth"} "$2" | awk '/requests in/ {print $1}')
    callgrind_control --dump=measured "$1" >/dev/null 2>&1
    sleep 1
    local ir
    ir=$(grep -h -E '^(summary|totals):' "$tmp"/cg."$1".out.* | head -1 | awk '{print $2}')
    echo "$((ir / n)) $n"
}

P=18191
valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.%p.out" "$BIN" --listen 127.0.0.1:$P \
    --data-dir "$tmp/data" --quota-rate 100000000 --log-format json >"$tmp/log" 2>&1 &
pids+=($!)
PID=$!
wait_for "http://127.0.0.1:$P/healthz"
ADMIN=$(cat "$tmp/data/admin-token")
TOKEN=$(curl -fs -X POST "http://127.0.0.1:$P/v1/tokens" -H "Authorization: Bearer $ADMIN" \
    -H 'content-type: application/json' -d '{"tenant": "bench"}' |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["token"])')
ID=$(curl -fs -X POST "http://127.0.0.1:$P/v1/sessions" -H "Authorization: Bearer $TOKEN" \
    -H 'content-type: application/json' -d '{"inertia": {"iz": 1, "jx": 0.5, "jy": 1.5, "jz": 2},
      "initial": {"theta": 0.2, "phi": -0.1}, "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
      "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}}' |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
URL="http://127.0.0.1:$P/v1/sessions/$ID/state"
curl -fs -H "Authorization: Bearer $TOKEN" "$URL" >"$tmp/state.json"
read -r G GN < <(count "$PID" "$URL" "$TOKEN")
kill "$PID"

Q=18192
valgrind --tool=callgrind --callgrind-out-file="$tmp/cg.%p.out" target/release/examples/baseline \
    127.0.0.1:$Q "$tmp/state.json" >/dev/null 2>&1 &
pids+=($!)
BPID=$!
wait_for "http://127.0.0.1:$Q/v1/sessions/x/state"
read -r B BN < <(count "$BPID" "http://127.0.0.1:$Q/v1/sessions/x/state")
echo "instructions per GET state: gimbald (auth + metrics + JSON access log) $G ($GN requests)," \
    "minimal handler $B ($BN requests)"
