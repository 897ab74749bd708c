"""A small Chrome DevTools Protocol client: starts a headless Chromium, opens pages, evaluates
JavaScript, dispatches real mouse and key input, records console errors, failed requests and
network traffic, intercepts requests, and takes screenshots.

One websocket to the browser carries every page's commands (flattened target sessions). A
reader thread files each answer under its id and hands events to the page they belong to.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import subprocess
import tempfile
import threading
import time
from pathlib import Path

from websockets.sync.client import connect


class CDPError(RuntimeError):
    pass


class Connection:
    def __init__(self, ws_url: str):
        self._stack = contextlib.ExitStack()
        self.ws = self._stack.enter_context(connect(ws_url, max_size=None, open_timeout=20, ping_interval=None))
        self.next_id = 0
        self.lock = threading.Lock()
        self.cond = threading.Condition()
        self.results: dict[int, dict] = {}
        self.listeners: dict[str | None, list] = {}
        self.closed = False
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self):
        try:
            for raw in self.ws:
                msg = json.loads(raw)
                if "id" in msg:
                    with self.cond:
                        self.results[msg["id"]] = msg
                        self.cond.notify_all()
                else:
                    for f in list(self.listeners.get(msg.get("sessionId"), [])):
                        f(msg)
        except Exception:  # the connection closed
            pass
        finally:
            with self.cond:
                self.closed = True
                self.cond.notify_all()

    def send_nowait(self, method: str, params: dict | None = None, session: str | None = None) -> int:
        with self.lock:
            self.next_id += 1
            mid = self.next_id
            msg = {"id": mid, "method": method, "params": params or {}}
            if session:
                msg["sessionId"] = session
            self.ws.send(json.dumps(msg))
        return mid

    def send(self, method: str, params: dict | None = None, session: str | None = None, timeout: float = 60):
        mid = self.send_nowait(method, params, session)
        deadline = time.monotonic() + timeout
        with self.cond:
            while mid not in self.results:
                left = deadline - time.monotonic()
                if left <= 0 or self.closed:
                    raise CDPError(f"{method}: no answer ({'closed' if self.closed else 'timeout'})")
                self.cond.wait(left)
            msg = self.results.pop(mid)
        if "error" in msg:
            raise CDPError(f"{method}: {msg['error']}")
        return msg.get("result", {})

    def listen(self, session: str | None, f):
        self.listeners.setdefault(session, []).append(f)

    def close(self):
        try:
            self._stack.close()
        except Exception:
            pass


class Browser:
    """A headless Chromium started for the tests, with its own empty profile."""

    FLAGS = [
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",  # (FLAG_GPU)
        "--enable-unsafe-swiftshader",  # WebGL in software, as on a machine without a GPU
        "--use-angle=swiftshader",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--disable-default-apps",
        "--disable-extensions",
        "--disable-quic",
        "--no-first-run",
        "--no-default-browser-check",
        "--mute-audio",
        "--enable-precise-memory-info",
        "--disable-background-timer-throttling",
        "--disable-renderer-backgrounding",
        "--disable-backgrounding-occluded-windows",
        # Nothing but this machine resolves: the viewer must need nothing else.
        "--host-resolver-rules=MAP * ~NOTFOUND , EXCLUDE 127.0.0.1, EXCLUDE localhost",
        "--window-size=1440,1000",
        "--remote-debugging-port=0",
    ]

    def __init__(self, executable: str | None = None):
        exe = executable or os.environ.get("CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
        if not exe:
            raise RuntimeError("no chromium found (install Debian's chromium, or set CHROMIUM)")
        self.profile = tempfile.mkdtemp(prefix="gimbald-chromium-")
        self.log = open(Path(self.profile) / "chromium.log", "wb")
        self.proc = subprocess.Popen(
            [exe, *self.FLAGS, f"--user-data-dir={self.profile}", "about:blank"],
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        port_file = Path(self.profile) / "DevToolsActivePort"
        deadline = time.monotonic() + 30
        while not port_file.exists() or len(port_file.read_text().splitlines()) < 2:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.log.flush()
                raise RuntimeError("chromium did not start: " + (Path(self.profile) / "chromium.log").read_text()[-2000:])
            time.sleep(0.05)
        port, path = port_file.read_text().splitlines()[:2]
        self.conn = Connection(f"ws://127.0.0.1:{port}{path}")
        self.version = self.conn.send("Browser.getVersion")

    def new_page(self, width=1440, height=1000, **kw) -> "Page":
        return Page(self, width, height, **kw)

    def close(self):
        try:
            self.conn.send("Browser.close", timeout=5)
        except Exception:
            pass
        self.conn.close()
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()
        shutil.rmtree(self.profile, ignore_errors=True)


class Page:
    """One tab. Records console errors, exceptions, failed and answered requests."""

    def __init__(self, browser: Browser, width: int, height: int, dark: bool = False, mobile: bool = False):
        self.browser = browser
        self.conn = browser.conn
        self.target = self.conn.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.conn.send("Target.attachToTarget", {"targetId": self.target, "flatten": True})["sessionId"]
        self.errors: list[str] = []
        self.failed: list[str] = []
        self.requests: list[str] = []
        self.responses: dict[str, dict] = {}
        self.encoded_bytes: dict[str, int] = {}
        self.blocked: list[str] = []
        self.allowed_origin: str | None = None
        self._req_urls: dict[str, str] = {}
        self.loaded = threading.Event()
        self.conn.listen(self.session, self._event)
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable")
        self.send("Network.setCacheDisabled", {"cacheDisabled": False})
        self.resize(width, height, mobile=mobile)
        self.send(
            "Emulation.setEmulatedMedia",
            {"features": [{"name": "prefers-color-scheme", "value": "dark" if dark else "light"}]},
        )
        self.send("Emulation.setFocusEmulationEnabled", {"enabled": True})
        self.send("Page.bringToFront")

    def send(self, method, params=None, timeout=60):
        return self.conn.send(method, params, self.session, timeout)

    def resize(self, width, height, mobile=None):
        if mobile is None:
            mobile = getattr(self, "mobile", False)
        self.mobile = mobile
        self.width, self.height = width, height
        self.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": mobile},
        )

    # -- events -----------------------------------------------------------------------

    def _event(self, msg):
        m, p = msg["method"], msg.get("params", {})
        if m == "Runtime.exceptionThrown":
            d = p["exceptionDetails"]
            self.errors.append("exception: " + (d.get("exception", {}).get("description") or d.get("text", "")))
        elif m == "Runtime.consoleAPICalled" and p["type"] in ("error", "assert"):
            self.errors.append("console.error: " + " ".join(str(a.get("value", a.get("description", ""))) for a in p["args"]))
        elif m == "Log.entryAdded" and p["entry"]["level"] == "error":
            e = p["entry"]
            self.errors.append(f"log: {e.get('text')} {e.get('url', '')}")
        elif m == "Network.requestWillBeSent":
            self.requests.append(p["request"]["url"])
            self._req_urls[p["requestId"]] = p["request"]["url"]
        elif m == "Network.responseReceived":
            r = p["response"]
            self.responses[r["url"]] = {"status": r["status"], "headers": {k.lower(): v for k, v in r["headers"].items()}}
            if r["status"] >= 400:
                self.failed.append(f"{r['status']} {r['url']}")
        elif m == "Network.loadingFinished":
            url = self._req_urls.get(p["requestId"])
            if url:
                self.encoded_bytes[url] = p.get("encodedDataLength", 0)
        elif m == "Network.loadingFailed":
            if not p.get("canceled"):
                self.failed.append(f"{p.get('errorText')} {self._req_urls.get(p['requestId'], '?')}")
        elif m == "Page.loadEventFired":
            self.loaded.set()
        elif m == "Fetch.requestPaused":
            url = p["request"]["url"]
            if self.allowed_origin and url.startswith(self.allowed_origin):
                self.conn.send_nowait("Fetch.continueRequest", {"requestId": p["requestId"]}, self.session)
            else:
                self.blocked.append(url)
                self.conn.send_nowait(
                    "Fetch.failRequest", {"requestId": p["requestId"], "errorReason": "BlockedByClient"}, self.session
                )

    # -- actions ----------------------------------------------------------------------

    def block_all_but(self, origin: str):
        """Fail every request that is not to `origin` (recorded in .blocked)."""
        self.allowed_origin = origin
        self.send("Fetch.enable", {"patterns": [{"urlPattern": "*"}]})

    def goto(self, url: str, timeout: float = 30):
        self.loaded.clear()
        r = self.send("Page.navigate", {"url": url})
        if r.get("errorText"):
            raise CDPError(f"navigate {url}: {r['errorText']}")
        if not self.loaded.wait(timeout):
            raise CDPError(f"{url} did not load in {timeout} s")

    def eval(self, expression: str, timeout: float = 60):
        r = self.send(
            "Runtime.evaluate",
            {"expression": expression, "returnByValue": True, "awaitPromise": True},
            timeout=timeout,
        )
        if "exceptionDetails" in r:
            d = r["exceptionDetails"]
            raise CDPError(f"eval failed: {d.get('exception', {}).get('description') or d.get('text')}\n{expression}")
        return r["result"].get("value")

    def wait_for(self, expression: str, timeout: float = 20, interval: float = 0.1, what: str = ""):
        deadline = time.monotonic() + timeout
        last = None
        # An element counts as true (returnByValue would give {} for it).
        probe = f"(() => {{ const v = ({expression}); return v instanceof Node ? true : v; }})()"
        while time.monotonic() < deadline:
            last = self.eval(probe)
            if last:
                return last
            time.sleep(interval)
        raise AssertionError(f"timed out waiting for {what or expression} (last value {last!r})")

    def rect(self, selector: str) -> dict:
        r = self.eval(
            f"(() => {{ const e = document.querySelector({json.dumps(selector)}); if (!e) return null;"
            " e.scrollIntoView({block: 'center'}); const r = e.getBoundingClientRect();"
            " return {x: r.left, y: r.top, width: r.width, height: r.height}; })()"
        )
        if r is None:
            raise AssertionError(f"no element {selector}")
        return r

    def click_at(self, x: float, y: float):
        for t in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.send(
                "Input.dispatchMouseEvent",
                {"type": t, "x": x, "y": y, "button": "left", "buttons": 1 if t == "mousePressed" else 0, "clickCount": 1},
            )

    def click(self, selector: str):
        r = self.rect(selector)
        self.click_at(r["x"] + r["width"] / 2, r["y"] + r["height"] / 2)

    def key(self, key: str, code: str | None = None, key_code: int | None = None):
        base = {"key": key, "code": code or key}
        if key_code:
            base["windowsVirtualKeyCode"] = key_code
        self.send("Input.dispatchKeyEvent", {"type": "keyDown", **base})
        self.send("Input.dispatchKeyEvent", {"type": "keyUp", **base})

    def screenshot(self, path: Path, full: bool = True):
        """A PNG of the page: the whole page (the viewport grown to its height, so WebGL
        canvases are composited as on screen), or only the viewport."""
        w, hgt = self.width, self.height
        if full:
            m = self.send("Page.getLayoutMetrics")
            total = int(min(m["cssContentSize"]["height"], 6000))
            if total > hgt:
                self.resize(w, total)
                time.sleep(0.6)
        data = self.send("Page.captureScreenshot", {"format": "png"})["data"]
        Path(path).write_bytes(base64.b64decode(data))
        if (self.width, self.height) != (w, hgt):
            self.resize(w, hgt)

    def gc(self):
        self.send("HeapProfiler.enable")
        self.send("HeapProfiler.collectGarbage")

    def close(self):
        try:
            self.conn.send("Target.closeTarget", {"targetId": self.target}, timeout=10)
        except CDPError:
            pass
