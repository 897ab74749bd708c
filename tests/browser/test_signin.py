"""Sign-in with authentication on (the default): a token given once in the page's fragment is
kept and sent with every request, and streams open with single-use tickets."""

from __future__ import annotations

import os
import re
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest

from conftest import ROOT, Rest, free_port


class AuthRest(Rest):
    def __init__(self, base, token):
        super().__init__(base)
        self.token = token

    def call(self, method, path, body=None, headers=None):
        return super().call(method, path, body, {"authorization": f"Bearer {self.token}", **(headers or {})})


@pytest.fixture(scope="module")
def auth_server():
    default_target = os.environ.get("CARGO_TARGET_DIR") or str(ROOT / "target")
    binary = os.environ.get("GIMBALD_BIN") or str(Path(default_target) / "release" / "gimbald")
    port = free_port()
    log = tempfile.NamedTemporaryFile(prefix="gimbald-browser-auth-", suffix=".log", delete=False)
    # Ephemeral with authentication on: the server prints its admin token once.
    proc = subprocess.Popen([binary, "--ephemeral", "--listen", f"127.0.0.1:{port}"],
                            stdout=log, stderr=subprocess.STDOUT)
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 30
    token = None
    while token is None:
        m = re.search(r"GIMBALD_TOKEN=(gmb_[0-9a-f]{64})", Path(log.name).read_text())
        if m:
            token = m.group(1)
        elif proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("no token printed: " + Path(log.name).read_text()[-2000:])
        else:
            time.sleep(0.05)
    while True:
        try:
            with urllib.request.urlopen(base + "/healthz", timeout=2):
                break
        except Exception:
            time.sleep(0.05)
    yield base, token
    proc.terminate()
    proc.wait(timeout=10)


def test_a_token_in_the_fragment_signs_the_viewer_in_and_streams_use_tickets(page, auth_server):
    base, token = auth_server
    rest = AuthRest(base, token)
    s = rest.create({"name": "signed in", "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                     "integrator": {"method": "rk4", "dt": 0.001},
                     "controller": {"type": "pid", "kp": [4, 4], "kd": [4, 4]},
                     "reference": {"type": "setpoint", "theta": 1, "phi": 0.5}})
    rest.ok("POST", f"/v1/sessions/{s['id']}/run", {"rate": 1})
    # Without a token the API refuses the page's requests.
    status, _, _ = Rest(base).call("GET", "/v1/sessions")
    assert status == 401
    page.goto(f"{base}/#token={token}")
    page.wait_for("document.querySelector('[data-testid=session-list]')?.textContent.includes('signed in')",
                  what="the list, fetched with the token")
    # The token left the address bar.
    assert page.eval("location.hash") == ""
    # The session view: its stream opens with a ticket and frames arrive.
    page.goto(f"{base}/sessions/{s['id']}")
    page.wait_for("document.querySelector('[data-testid=stream-status]').dataset.state === 'open'",
                  what="stream open with a ticket")
    page.wait_for("(window.gimbaldViewer?.stats().stream?.frames ?? 0) > 3", what="frames")
