"""Fixtures of the browser tests: the real gimbald binary on a loopback port, one headless
Chromium, a fresh tab per test (closed after it, with its console errors checked), the REST
client the tests check the page against, and the folder screenshots go to.

Environment: GIMBALD_BIN (default: $CARGO_TARGET_DIR or target, /release/gimbald), CHROMIUM
(default: chromium on PATH), GIMBALD_SCREENSHOTS (default: a new temporary folder), and
GIMBALD_WEB_DIR, passed to the server (serve web/ from disk while developing).
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

from cdp import Browser

ROOT = Path(__file__).resolve().parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Rest:
    """The REST API, for setting up sessions and checking what the page shows."""

    def __init__(self, base: str):
        self.base = base

    def call(self, method: str, path: str, body=None, headers=None):
        data = None if body is None else json.dumps(body).encode()
        h = {"content-type": "application/json", "accept": "application/json", **(headers or {})}
        req = urllib.request.Request(self.base + path, data=data, method=method, headers=h)
        try:
            with urllib.request.urlopen(req, timeout=30) as r:
                text = r.read().decode()
                return r.status, (json.loads(text) if text and "json" in r.headers.get("content-type", "") else text), r.headers
        except urllib.error.HTTPError as e:
            text = e.read().decode()
            return e.code, (json.loads(text) if text.startswith("{") else text), e.headers

    def ok(self, method, path, body=None):
        status, data, _ = self.call(method, path, body)
        assert 200 <= status < 300, f"{method} {path}: {status} {data}"
        return data

    def create(self, body):
        return self.ok("POST", "/v1/sessions", body)

    def state(self, sid):
        return self.ok("GET", f"/v1/sessions/{sid}/state")


@pytest.fixture(scope="session")
def server():
    default_target = os.environ.get("CARGO_TARGET_DIR") or str(ROOT / "target")
    binary = os.environ.get("GIMBALD_BIN") or str(Path(default_target) / "release" / "gimbald")
    if not Path(binary).exists():
        pytest.exit(f"no gimbald binary at {binary}: run cargo build --release --bin gimbald", 2)
    port = free_port()
    log = tempfile.NamedTemporaryFile(prefix="gimbald-browser-", suffix=".log", delete=False)
    env = {**os.environ, "GIMBALD_LOG": os.environ.get("GIMBALD_LOG", "gimbald=info")}
    proc = subprocess.Popen(
        # Authentication off (loopback): these tests are about the viewer, not sign-in.
        [binary, "--ephemeral", "--no-auth", "--listen", f"127.0.0.1:{port}", "--max-sessions",
         "200"],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=env,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    while True:
        try:
            with urllib.request.urlopen(base + "/healthz", timeout=2):
                break
        except Exception:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError("gimbald did not start: " + Path(log.name).read_text()[-2000:])
            time.sleep(0.05)
    yield base
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
    print(f"\ngimbald log: {log.name}")


@pytest.fixture(scope="session")
def rest(server):
    return Rest(server)


@pytest.fixture(scope="session")
def browser():
    b = Browser()
    print(f"\nbrowser: {b.version.get('product')}")
    yield b
    b.close()


@pytest.fixture(scope="session")
def shots():
    d = Path(os.environ.get("GIMBALD_SCREENSHOTS") or tempfile.mkdtemp(prefix="gimbald-screenshots-"))
    d.mkdir(parents=True, exist_ok=True)
    yield d
    print(f"\nscreenshots written to {d}:")
    for p in sorted(d.glob("*.png")):
        print(f"  {p}")


@pytest.fixture
def page(browser, server):
    """A fresh tab; after the test, no console error or failed request may have happened
    (tests that expect some clear them)."""
    p = browser.new_page()
    yield p
    errors, failed = list(p.errors), list(p.failed)
    p.close()
    assert not errors, f"console errors: {errors}"
    assert not failed, f"failed requests: {failed}"
