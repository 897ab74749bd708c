#!/usr/bin/env bash
# The Foxglove endpoint and MCAP recordings checked with clients nobody here wrote: Foxglove's
# TypeScript client (@foxglove/ws-protocol, under node) with Foxglove's schema definitions
# (@foxglove/schemas), and the official Python MCAP reader (PyPI `mcap`), against the real
# gimbald release binary with authentication on (two tenants).
#
#   bash scripts/foxglove_test.sh
#
# Needs node and npm, python3, and the binary (cargo build --release --bin gimbald; found under
# $CARGO_TARGET_DIR or target/, or named by GIMBALD_BIN). Installs the pinned npm packages
# (tests/foxglove/package.json) and a venv with tests/foxglove/requirements.txt on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)

BIN="${GIMBALD_BIN:-${CARGO_TARGET_DIR:-target}/release/gimbald}"
if [ ! -x "$BIN" ]; then
  echo "foxglove_test.sh: no gimbald binary at $BIN (cargo build --release --bin gimbald)" >&2
  exit 2
fi
(cd tests/foxglove && { [ -d node_modules/@foxglove/ws-protocol ] || npm ci --no-audit --no-fund --silent; })
VENV="${GIMBALD_FOXGLOVE_VENV:-${TMPDIR:-/tmp}/gimbald-foxglove-venv}"
if [ ! -x "$VENV/bin/python" ]; then python3 -m venv "$VENV"; fi
if ! "$VENV/bin/python" -c 'import mcap, pytest' 2>/dev/null; then
  "$VENV/bin/pip" install -q -r tests/foxglove/requirements.txt
fi

DATA=$(mktemp -d "${TMPDIR:-/tmp}/gimbald-foxglove.XXXXXX")
PORT=$("$VENV/bin/python" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
export GIMBALD_TOKEN=$("$BIN" --data-dir "$DATA" token create --tenant alice 2>/dev/null)
export GIMBALD_OTHER_TOKEN=$("$BIN" --data-dir "$DATA" token create --tenant bob 2>/dev/null)
"$BIN" --data-dir "$DATA" --listen "127.0.0.1:$PORT" >"$DATA/server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true; wait $SERVER 2>/dev/null || true; rm -rf "$DATA"' EXIT
export GIMBALD_URL="http://127.0.0.1:$PORT"
for _ in $(seq 100); do
  if curl -sf "$GIMBALD_URL/healthz" >/dev/null 2>&1; then break; fi
  sleep 0.1
done

echo "-- Foxglove's client against /v1/foxglove"
(cd tests/foxglove && node --test --test-concurrency=1 live.test.js) || { tail -50 "$DATA/server.log"; exit 1; }
echo "-- MCAP downloads read with the official reader"
(cd tests/foxglove && "$VENV/bin/python" -m pytest -p no:cacheprovider -q -rA test_mcap.py) || { tail -50 "$DATA/server.log"; exit 1; }
