#!/usr/bin/env bash
# The viewer's browser tests: headless Chromium (Debian's `chromium`) driven over the Chrome
# DevTools protocol against the real gimbald release binary (tests/browser/).
#
#   bash scripts/browser_test.sh [pytest args...]
#
# Needs the binary (cargo build --release --bin gimbald; found under $CARGO_TARGET_DIR or
# target/, or named by GIMBALD_BIN) and chromium on PATH (or CHROMIUM). Creates a venv with the
# pinned Python dependencies (tests/browser/requirements.txt) on first use. Screenshots go to
# $GIMBALD_SCREENSHOTS (default: a new temporary folder); the run prints where.
set -euo pipefail
cd "$(dirname "$0")/.."

VENV="${GIMBALD_BROWSER_VENV:-${TMPDIR:-/tmp}/gimbald-browser-venv}"
if [ ! -x "$VENV/bin/python" ]; then python3 -m venv "$VENV"; fi
if ! "$VENV/bin/python" -c 'import pytest, websockets' 2>/dev/null; then
  "$VENV/bin/pip" install -q -r tests/browser/requirements.txt
fi
if ! command -v "${CHROMIUM:-chromium}" >/dev/null; then
  echo "browser_test.sh: no chromium (apt-get install chromium, or set CHROMIUM)" >&2
  exit 2
fi
BIN="${GIMBALD_BIN:-${CARGO_TARGET_DIR:-target}/release/gimbald}"
if [ ! -x "$BIN" ]; then
  echo "browser_test.sh: no gimbald binary at $BIN (cargo build --release --bin gimbald)" >&2
  exit 2
fi
export GIMBALD_BIN="$(cd "$(dirname "$BIN")" && pwd)/$(basename "$BIN")"
export GIMBALD_SCREENSHOTS="${GIMBALD_SCREENSHOTS:-$(mktemp -d "${TMPDIR:-/tmp}/gimbald-screenshots.XXXXXX")}"
cd tests/browser
exec "$VENV/bin/python" -m pytest -p no:cacheprovider -q -rA "$@"
