#!/usr/bin/env bash
# What durability costs, measured with the load tool on loopback (release builds):
#  1. 64 clients stepping their own sessions by one interval per request for DURATION s, on a
#     server with --ephemeral and on one with the default SQLite store: acknowledged steps/s
#     and latency p50/p99 of each;
#  2. restore: SESSIONS sessions with full histories (10,000 samples), the server killed with
#     SIGKILL and restarted: time until it answers, and the restore time it logs;
#     the store's size on disk.
# Usage: scripts/store_bench.sh [DURATION=10] [SESSIONS=1000]
set -euo pipefail
cd "$(dirname "$0")/.."
DURATION=${1:-10}
SESSIONS=${2:-1000}
T="${CARGO_TARGET_DIR:-target}/release"
cargo build --release --locked --bin gimbald --example load >/dev/null
BIN="$T/gimbald"
LOAD="$T/examples/load"
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
wait_up() {
  for _ in $(seq 1 600); do
    curl -fsS "http://127.0.0.1:$1/healthz" >/dev/null 2>&1 && return 0
    sleep 0.05
  done
  echo "server on $1 did not start" >&2; return 1
}
WORK=$(mktemp -d)
PIDS=()
trap 'for p in "${PIDS[@]}"; do kill -9 "$p" 2>/dev/null || true; done; rm -rf "$WORK"' EXIT

for store in ephemeral sqlite; do
  P=$(port)
  if [ $store = ephemeral ]; then
    "$BIN" --listen "127.0.0.1:$P" --no-auth --ephemeral >"$WORK/$store.log" 2>&1 &
  else
    "$BIN" --listen "127.0.0.1:$P" --no-auth --data-dir "$WORK/steps-data" >"$WORK/$store.log" 2>&1 &
  fi
  S=$!; PIDS+=("$S")
  wait_up "$P"
  echo "== $store: 64 clients, POST step {\"steps\": 1}, ${DURATION} s"
  "$LOAD" --mode steps --url "http://127.0.0.1:$P" --sessions 64 --warmup 2 --duration "$DURATION" | grep -v '^SUMMARY' || true
  kill -TERM "$S"; wait "$S" || true
done

echo "== restore: $SESSIONS sessions with full histories, SIGKILL, restart"
P=$(port)
DATA="$WORK/restore-data"
"$BIN" --listen "127.0.0.1:$P" --no-auth --data-dir "$DATA" --max-sessions $((SESSIONS + 10)) >"$WORK/fill.log" 2>&1 &
S=$!; PIDS+=("$S")
wait_up "$P"
"$LOAD" --mode fill --url "http://127.0.0.1:$P" --sessions "$SESSIONS" --connect-concurrency 16 | grep -v '^SUMMARY'
kill -9 "$S"; wait "$S" 2>/dev/null || true
echo "store on disk: $(du -sk "$DATA" | cut -f1) KiB for $SESSIONS sessions ($(ls "$DATA" | tr '\n' ' '))"
start=$(date +%s.%N)
"$BIN" --listen "127.0.0.1:$P" --no-auth --data-dir "$DATA" --max-sessions $((SESSIONS + 10)) >"$WORK/restore.log" 2>&1 &
S=$!; PIDS+=("$S")
wait_up "$P"
end=$(date +%s.%N)
echo "answering $(python3 -c "print(f'{$end - $start:.2f}')") s after start; the server says: $(grep -o 'sessions restored.*' "$WORK/restore.log" | sed 's/\x1b\[[0-9;]*m//g')"
n=$(curl -fsS "http://127.0.0.1:$P/v1/sessions" | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["sessions"]))')
echo "sessions listed after restart: $n"
echo "RSS after restore: $(grep VmRSS /proc/$S/status | awk '{print $2, $3}')"
