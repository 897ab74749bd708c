#!/usr/bin/env bash
# Make the README's sweep pictures: run docs/sweeps/basin-map.json through POST /v1/sweeps on
# the release binary and save GET /v1/sweeps/{id}/map.png as the basin map and as a settling-
# time heat map under docs/sweeps/.
#
#   bash scripts/sweep_picture.sh
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${GIMBALD_BIN:-${CARGO_TARGET_DIR:-target}/release/gimbald}"
[ -x "$BIN" ] || cargo build --release --locked --bin gimbald
PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$BIN" --ephemeral --no-auth --listen "127.0.0.1:$PORT" >/dev/null 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
python3 - "$PORT" <<'PY'
import json, sys, time, urllib.request
base = f"http://127.0.0.1:{sys.argv[1]}"
for _ in range(100):
    try:
        urllib.request.urlopen(base + "/healthz"); break
    except OSError:
        time.sleep(0.1)
spec = open("docs/sweeps/basin-map.json", "rb").read()
req = urllib.request.Request(base + "/v1/sweeps", data=spec, headers={"content-type": "application/json"})
sweep = json.load(urllib.request.urlopen(req))
while sweep["status"] in ("queued", "running"):
    time.sleep(0.5)
    sweep = json.load(urllib.request.urlopen(f"{base}/v1/sweeps/{sweep['id']}"))
print(f"{sweep['status']}: {sweep['runs_done']} runs in {sweep['elapsed_seconds']:.1f} s;",
      "equilibria:", [(e["kind"], e["runs"]) for e in sweep["equilibria"]], file=sys.stderr)
for query, name in [("", "basin-map.png"), ("?metric=settling_time", "settling-time.png")]:
    png = urllib.request.urlopen(f"{base}/v1/sweeps/{sweep['id']}/map.png{query}").read()
    open(f"docs/sweeps/{name}", "wb").write(png)
PY
