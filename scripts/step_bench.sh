#!/usr/bin/env bash
# The closed loop through the service against plain C, in one run: `POST step {"steps": N}`
# on a PID session (RK4 dt 1e-3, the PD law of benches/c/pd_rk4.c, Figure 10 inertia,
# setpoint (1, 0.5)), best of REPEATS, as ns per step of the request's wall time, next to the C
# loop (gcc -O2) of the same system and law. Each request starts from the state the last one
# left, so the history (2,000 samples by default) is full after the first.
# Usage: scripts/step_bench.sh [STEPS] [REPEATS]   (gcc and curl must be installed)
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${1:-100000}
REPEATS=${2:-20}
cargo build --release -q --bin gimbald
tmp=$(mktemp -d)
pid=
cleanup() {
    [ -n "$pid" ] && kill "$pid" 2>/dev/null || true
    wait 2>/dev/null || true
    rm -rf "$tmp"
}
trap cleanup EXIT
gcc -O2 -o "$tmp/pd_rk4" benches/c/pd_rk4.c -lm
URL=http://127.0.0.1:18091
target/release/gimbald --listen 127.0.0.1:18091 --no-auth --ephemeral >"$tmp/server.log" 2>&1 &
pid=$!
for _ in $(seq 1 200); do
    curl -fs "$URL/healthz" >/dev/null 2>&1 && break
    sleep 0.05
done
ID=$(curl -fs -X POST "$URL/v1/sessions" -H 'content-type: application/json' -d '{
  "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
  "integrator": {"method": "rk4", "dt": 0.001},
  "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
  "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}}' |
    python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
best=
for _ in $(seq 1 "$REPEATS"); do
    s=$(curl -fs -o /dev/null -w '%{time_total}' -X POST "$URL/v1/sessions/$ID/step" \
        -H 'content-type: application/json' -d "{\"steps\": $STEPS}")
    best=$(python3 -c "print(min(float('$s'), float('${best:-1e9}')))")
done
C=$("$tmp/pd_rk4" "$STEPS" "$REPEATS" | awk '{print $1}')
python3 - "$best" "$STEPS" "$C" <<'PY'
import sys
best, steps, c = float(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
svc = best / steps * 1e9
print(f"POST step {{\"steps\": {steps}}} on a PID session: {svc:.1f} ns/step (best request "
      f"{best * 1e3:.2f} ms); C loop (gcc -O2): {c:.1f} ns/step; ratio {svc / c:.2f}x")
PY
