#!/usr/bin/env bash
# GET /v1/sessions/{id}/state requests/s, in one run, against:
#   1. gimbald as deployed: authentication on (a tenant token, so the quota bucket is checked),
#      metrics, access log (JSON, to a file), the default durable store;
#   2. gimbald --no-auth (same otherwise);
#   3. a minimal axum handler returning the same bytes pre-serialized (examples/baseline).
# Each line gives requests/s and the server's CPU time per request (user + system, from /proc),
# which a busy machine disturbs less than the rate.
# Usage: scripts/state_bench.sh [SECONDS] [CONNECTIONS]   (wrk must be installed)
# GIMBALD_BIN=path runs that gimbald binary instead of building one (for a before/after).
# PIN=1 runs the servers on CPU 0 and wrk (one thread) on CPU 1 (needs taskset), so the load tool
# does not take the servers' CPU and the rates compare the servers alone.
set -euo pipefail
cd "$(dirname "$0")/.."
SECS=${1:-10}
CONNS=${2:-64}
cargo build --release -q --bin gimbald --example baseline
BIN=${GIMBALD_BIN:-target/release/gimbald}
SERVE=()
LOAD=(wrk -t2)
if [ "${PIN:-0}" = 1 ]; then
    SERVE=(taskset -c 0)
    LOAD=(taskset -c 1 wrk -t1)
fi
BASE=target/release/examples/baseline
tmp=$(mktemp -d)
pids=()
cleanup() {
    for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
    wait 2>/dev/null || true
    rm -rf "$tmp"
}
trap cleanup EXIT

wait_up() {
    for _ in $(seq 1 200); do
        curl -fs "$1/healthz" >/dev/null 2>&1 && return 0
        sleep 0.05
    done
    echo "server at $1 did not start" >&2
    exit 1
}

AUTH=http://127.0.0.1:18081
OPEN=http://127.0.0.1:18082
FLAT=http://127.0.0.1:18083
"${SERVE[@]}" "$BIN" --listen 127.0.0.1:18081 --data-dir "$tmp/auth" --quota-rate 100000000 \
    --log-format json >"$tmp/auth.log" 2>&1 &
pids+=($!)
PID_AUTH=$!
"${SERVE[@]}" "$BIN" --listen 127.0.0.1:18082 --data-dir "$tmp/open" --no-auth \
    --log-format json >"$tmp/open.log" 2>&1 &
pids+=($!)
PID_OPEN=$!
wait_up "$AUTH"
wait_up "$OPEN"
ADMIN=$(cat "$tmp/auth/admin-token")
TOKEN=$(curl -fs -X POST "$AUTH/v1/tokens" -H "Authorization: Bearer $ADMIN" \
    -H 'content-type: application/json' -d '{"tenant": "bench"}' |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["token"])')
SESSION='{"inertia": {"iz": 1, "jx": 0.5, "jy": 1.5, "jz": 2},
  "initial": {"theta": 0.2, "phi": -0.1},
  "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
  "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}}'
new_session() { # URL [TOKEN]
    curl -fs -X POST "$1/v1/sessions" ${2:+-H "Authorization: Bearer $2"} \
        -H 'content-type: application/json' -d "$SESSION" |
        python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])'
}
A_ID=$(new_session "$AUTH" "$TOKEN")
O_ID=$(new_session "$OPEN")
curl -fs "$OPEN/v1/sessions/$O_ID/state" >"$tmp/state.json"
"${SERVE[@]}" "$BASE" 127.0.0.1:18083 "$tmp/state.json" &
pids+=($!)
PID_FLAT=$!
wait_up_flat() {
    for _ in $(seq 1 200); do
        curl -fs "$FLAT/v1/sessions/x/state" >/dev/null 2>&1 && return 0
        sleep 0.05
    done
    exit 1
}
wait_up_flat

# CPU seconds (user + system) a process has used, from /proc.
cpu() { awk -v hz="$(getconf CLK_TCK)" '{print ($14 + $15) / hz}' "/proc/$1/stat"; }

rate() { # NAME PID URL [TOKEN]; prints "req/s cpu-us-per-request"
    local c0 c1 out rps p99 non2xx total us
    c0=$(cpu "$2")
    out=$("${LOAD[@]}" -c"$CONNS" -d"${SECS}s" --latency ${4:+-H "Authorization: Bearer $4"} "$3")
    c1=$(cpu "$2")
    rps=$(awk '/Requests\/sec/ {print $2}' <<<"$out")
    p99=$(awk '$1 == "99%" {print $2}' <<<"$out")
    non2xx=$(awk '/Non-2xx/ {print $NF}' <<<"$out")
    total=$(awk '/requests in/ {print $1}' <<<"$out")
    us=$(python3 -c "print(f'{($c1 - $c0) / $total * 1e6:.1f}')")
    printf '%-34s %10s req/s  %6s us CPU/request  p99 %8s  non-2xx %s\n' \
        "$1" "$rps" "$us" "$p99" "${non2xx:-0}" >&2
    echo "$rps $us"
}
echo "GET state, body $(wc -c <"$tmp/state.json") bytes, ${LOAD[*]} -c$CONNS -d${SECS}s:" >&2
R_FLAT=$(rate "minimal axum handler" "$PID_FLAT" "$FLAT/v1/sessions/$O_ID/state")
R_AUTH=$(rate "gimbald, auth + metrics" "$PID_AUTH" "$AUTH/v1/sessions/$A_ID/state" "$TOKEN")
R_OPEN=$(rate "gimbald --no-auth (metrics on)" "$PID_OPEN" "$OPEN/v1/sessions/$O_ID/state")
python3 - $R_FLAT $R_AUTH $R_OPEN <<'PY'
import sys
flat, flat_us, auth, auth_us, open_, open_us = map(float, sys.argv[1:])
print(f"auth + metrics: {auth / flat:.0%} of the minimal handler's requests/s "
      f"({flat_us / auth_us:.0%} by server CPU per request); --no-auth: {open_ / flat:.0%} "
      f"({flat_us / open_us:.0%})")
PY
