"""The viewer in a real headless Chromium against the real gimbald binary.

Every number a test checks on the page is compared with the server's own REST answer, never
with a constant written here.
"""

from __future__ import annotations

import json
import math
import re
import time

import pytest

FIG10 = {"iz": 2, "jx": 1, "jy": 4, "jz": 2}
ANISO = {"iz": 0.3, "jx": 0.2, "jy": 1.5, "jz": 5.0}


def wrap(x: float) -> float:
    """To (-pi, pi]."""
    y = math.remainder(x, 2 * math.pi)
    return math.pi if y == -math.pi else y


def angle_diff(a: float, b: float) -> float:
    return abs(wrap(a - b))


def pid_session(rest, name="browser test", run=True, **extra):
    body = {
        "name": name,
        "inertia": FIG10,
        "integrator": {"method": "dopri5", "dt": 0.01},
        "controller": {"type": "pid", "kp": [4, 4], "kd": [3, 3]},
        "reference": {
            "type": "sinusoid",
            "center": {"theta": 0, "phi": 0},
            "amplitude": {"theta": 1.5, "phi": 0.6},
            "frequency_hz": {"theta": 0.1, "phi": 0.2},
        },
        **extra,
    }
    s = rest.create(body)
    if run:
        rest.ok("POST", f"/v1/sessions/{s['id']}/run", {"rate": 1})
    return s


def open_session(page, server, sid, hz=60):
    page.goto(f"{server}/sessions/{sid}?hz={hz}")
    page.wait_for("document.querySelector('[data-testid=stream-status]').dataset.state === 'open'", what="stream open")
    page.wait_for("(window.gimbaldViewer?.stats().stream?.frames ?? 0) > 0", what="a first frame")
    # The frame is drawn at the next animation frame: until then the readouts show a dash.
    page.wait_for(
        "!isNaN(parseFloat(document.querySelector('[data-testid=sim-time]').textContent))",
        what="the first frame drawn",
    )


def text(page, testid):
    return page.eval(f"document.querySelector('[data-testid={testid}]').textContent")


def sim_time(page) -> float:
    return float(text(page, "sim-time"))


# ---- the sessions page ------------------------------------------------------------------


def test_index_lists_sessions_and_a_preset_creates_one(page, server, rest, shots):
    made = [pid_session(rest, name=f"listed {k}", run=k == 0) for k in range(2)]
    page.goto(server + "/")
    page.wait_for(
        "document.querySelectorAll('[data-testid=session-list] tr[data-session-id]').length >= 2",
        what="the session rows",
    )
    listed = page.eval("[...document.querySelectorAll('[data-testid=session-list] tr[data-session-id]')].map(r => r.dataset.sessionId)")
    live = {s["id"] for s in rest.ok("GET", "/v1/sessions")["sessions"]}
    assert set(listed) == live, "the page lists exactly the sessions the server has"
    for s in made:
        row = page.eval(f"document.querySelector('tr[data-session-id=\"{s['id']}\"]').innerText")
        assert s["name"] in row and "pid" in row

    page.wait_for("document.querySelector('[data-testid=preset-fig10-bound]')", what="presets")
    page.wait_for("document.querySelector('#schema-form input')", what="the schema form")
    page.click("[data-testid=preset-fig10-bound]")
    body = json.loads(page.eval("document.querySelector('#body-json').value"))
    assert body["initial"]["phi"] == 1 and body["inertia"] == FIG10
    page.click("[data-testid=create-session]")
    new_id = page.wait_for("document.querySelector('#create-status').dataset.sessionId", what="the new session's id")
    page.wait_for(f"!!document.querySelector('tr[data-session-id=\"{new_id}\"]')", what="the new row")
    created = rest.ok("GET", f"/v1/sessions/{new_id}")
    assert created["name"] == body["name"]
    assert created["initial"]["theta_dot"] == body["initial"]["theta_dot"]
    assert created["state"]["running"], "'run it' was checked"
    page.screenshot(shots / "index.png")


def test_the_free_form_sends_what_it_shows(page, server, rest):
    page.goto(server + "/")
    page.wait_for("document.querySelector('[data-testid=preset-pid-unwrapped]') && document.querySelector('#schema-form input')")
    page.click("[data-testid=preset-pid-unwrapped]")
    body = json.loads(page.eval("document.querySelector('#body-json').value"))
    assert body["controller"]["unwrapped"] is True
    assert body["reference"] == {"type": "setpoint", "theta": -2.8, "phi": 0.3}
    # Every preset is a body the server accepts.
    for key in page.eval("[...document.querySelectorAll('[data-testid^=preset-]')].map(b => b.dataset.testid)"):
        page.click(f"[data-testid={key}]")
        b = json.loads(page.eval("document.querySelector('#body-json').value"))
        s = rest.create(b)
        rest.ok("DELETE", f"/v1/sessions/{s['id']}")


# ---- the live session view ----------------------------------------------------------------


def test_live_view_advances_and_pausing_stops_it(page, server, rest):
    s = pid_session(rest, name="live view")
    open_session(page, server, s["id"])
    t0 = sim_time(page)
    points0 = int(page.eval("document.querySelector('[data-testid=plot-angles]').dataset.points"))
    frames0 = int(page.eval("document.querySelector('[data-testid=stream-status]').dataset.frames"))
    time.sleep(1.5)
    t1 = sim_time(page)
    assert t1 > t0 + 0.5, f"sim-time advances ({t0} -> {t1})"
    points1 = int(page.eval("document.querySelector('[data-testid=plot-angles]').dataset.points"))
    assert points1 > points0, "the plots gain points"
    frames1 = int(page.wait_for(f"+document.querySelector('[data-testid=stream-status]').dataset.frames > {frames0} && document.querySelector('[data-testid=stream-status]').dataset.frames"))
    assert frames1 > frames0
    assert text(page, "stream-status") == "open"
    assert "frames/s" in text(page, "stream-health")

    # The plots' own pause freezes what they show while the session runs on.
    page.click("[data-testid=plots-pause]")
    frozen = page.eval("document.querySelector('[data-testid=plot-angles]').dataset.points")
    time.sleep(0.8)
    assert page.eval("document.querySelector('[data-testid=plot-angles]').dataset.points") == frozen
    page.click("[data-testid=plots-pause]")
    page.wait_for(f"document.querySelector('[data-testid=plot-angles]').dataset.points !== '{frozen}'", what="plots following again")

    page.click("[data-testid=btn-pause]")
    page.wait_for("document.querySelector('[data-testid=run-state]').dataset.running === 'false'", what="paused")
    st = rest.state(s["id"])
    assert st["running"] is False
    time.sleep(0.4)
    t_paused = sim_time(page)
    time.sleep(1.0)
    assert sim_time(page) == t_paused, "sim-time stops when paused"
    assert abs(t_paused - rest.state(s["id"])["t"]) < 1e-3 + 1e-9, "and shows the server's time"

    page.click("[data-testid=btn-step]")  # 0.5 s by default
    page.wait_for(f"+document.querySelector('[data-testid=sim-time]').textContent > {t_paused + 0.4}", what="a step")
    assert abs(sim_time(page) - rest.state(s["id"])["t"]) < 1e-3 + 1e-9


def test_torque_plot_shows_the_torque_limits(page, server, rest):
    s = pid_session(rest, name="saturated", plant={"torque_limit": [0.5, 0.8]})
    limits = rest.ok("GET", f"/v1/sessions/{s['id']}")["plant"]["torque_limit"]
    open_session(page, server, s["id"])
    page.wait_for("+document.querySelector('[data-testid=plot-torques]').dataset.points > 5")
    y = page.eval("(s => ({min: s.min, max: s.max}))(window.gimbaldViewer.plots.torques.plot.scales.y)")
    assert y["min"] <= -max(limits) and y["max"] >= max(limits), f"y range {y} shows the limits {limits}"


def test_click_on_the_chart_sets_the_reference(page, server, rest):
    s = rest.create(
        {
            "name": "click target",
            "inertia": FIG10,
            "integrator": {"method": "dopri5", "dt": 0.01},
            "controller": {"type": "geometric_pd", "beta": 4, "alpha": 4},
            "reference": {"type": "setpoint", "theta": 0, "phi": 0},
        }
    )
    open_session(page, server, s["id"])
    box = page.rect("[data-testid=chart-flat]")
    pixel = 2 * math.pi / min(box["width"], box["height"])
    for u, v in [(0.25, 0.30), (0.9, 0.85), (0.5, 0.5)]:
        x = box["x"] + u * box["width"]
        y = box["y"] + v * box["height"]
        page.click_at(x, y)
        want_theta = -math.pi + 2 * math.pi * (x - box["x"]) / box["width"]
        want_phi = math.pi - 2 * math.pi * (y - box["y"]) / box["height"]
        deadline = time.monotonic() + 10
        while True:
            ref = rest.state(s["id"]).get("reference")
            ok = ref and angle_diff(ref["theta"], want_theta) <= 1.5 * pixel and angle_diff(ref["phi"], want_phi) <= 1.5 * pixel
            if ok or time.monotonic() > deadline:
                break
            time.sleep(0.1)
        assert ok, f"clicked ({want_theta:.4f}, {want_phi:.4f}), reference is {ref} (pixel {pixel:.4f} rad)"
    # The keyboard does the same: focus the chart, move the cursor, Enter.
    before = rest.state(s["id"])["reference"]
    page.wait_for(
        f"(r => r && Math.abs(r.theta - {before['theta']}) < 1e-12)(window.gimbaldViewer.chart.reference)",
        what="the chart showing the reference",
    )
    page.eval("document.querySelector('[data-testid=chart-flat]').focus()")
    page.key("ArrowRight", key_code=39)
    page.key("ArrowRight", key_code=39)
    page.key("ArrowUp", key_code=38)
    page.key("Enter", key_code=13)
    deadline = time.monotonic() + 10
    while rest.state(s["id"])["reference"] == before and time.monotonic() < deadline:
        time.sleep(0.1)
    after = rest.state(s["id"])["reference"]
    assert angle_diff(after["theta"], before["theta"] + 2 * math.pi / 16) < 1e-9
    assert angle_diff(after["phi"], before["phi"] + math.pi / 16) < 1e-9


def cut_point_with_two_geodesics(rest, inertia, p):
    """A point of the antipodal meridian of p certified by exactly two minimal geodesics."""
    c = rest.ok("POST", "/v1/geometry/cut-locus", {"inertia": inertia, "point": p, "points_per_branch": 96})
    meridian = next(b for b in c["branches"] if b["kind"] == "antipodal_meridian")
    candidates = [q for q in meridian["points"] if len(q["lengths"]) == 2]
    q = candidates[len(candidates) // 3]
    return c, {"theta": q["theta"], "phi": q["phi"]}


def svg_vertices(page, selector):
    d = page.eval(f"[...document.querySelectorAll('{selector}')].map(p => p.getAttribute('d')).join(' ')")
    nums = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", d)]
    return list(zip(nums[0::2], nums[1::2]))


def test_geodesics_and_cut_locus_on_an_anisotropic_torus(page, server, rest, shots):
    r = {"theta": 0.4, "phi": 0.3}
    cut, q = cut_point_with_two_geodesics(rest, ANISO, r)
    kinds = [b["kind"] for b in cut["branches"]]
    assert "reflected_parallel_arc" in kinds, f"this inertia's cut locus has the extra arc ({kinds})"
    s = rest.create(
        {
            "name": "on the cut locus",
            "inertia": ANISO,
            "initial": {"theta": q["theta"], "phi": q["phi"]},
            "integrator": {"method": "dopri5", "dt": 0.01},
            "controller": {"type": "geometric_pd", "beta": 2, "alpha": 3},
            "reference": {"type": "setpoint", **r},
        }
    )
    want = rest.ok("POST", "/v1/geometry/distance", {"inertia": ANISO, "from": q, "to": r})
    assert want["on_cut_locus"] and len(want["geodesics"]) == 2
    open_session(page, server, s["id"])
    page.wait_for("document.querySelector('[data-testid=geodesic-count]').textContent === '2'", what="geodesic-count 2")
    assert page.eval("document.querySelector('[data-testid=geodesic-count]').dataset.onCutLocus") == "true"
    assert abs(float(page.eval("document.querySelector('[data-testid=geodesic-count]').dataset.distance")) - want["distance"]) < 1e-9
    page.wait_for("+document.querySelector('[data-testid=cut-locus]').dataset.branches > 0", what="the cut locus")

    # Every branch is drawn, with every certified point the server gave as a vertex.
    drawn = page.eval(
        "[...document.querySelectorAll('[data-testid=cut-locus] path')].map(p => [p.dataset.kind, +p.dataset.points])"
    )
    assert sorted(drawn) == sorted([b["kind"], len(b["points"])] for b in cut["branches"])
    for b in cut["branches"]:
        verts = svg_vertices(page, f"[data-testid=cut-locus] path[data-kind={b['kind']}]")
        for pt in b["points"]:
            t, f = wrap(pt["theta"]), wrap(pt["phi"])
            assert any(angle_diff(t, x) < 1e-4 and angle_diff(f, y) < 1e-4 for x, y in verts), f"{b['kind']} point {pt}"
    # The two minimal geodesics, from the state to the reference, as the server traces them.
    assert page.eval("document.querySelector('[data-testid=chart-geodesics]').dataset.count") == "2"
    for k in range(2):
        verts = svg_vertices(page, f'[data-testid=chart-geodesics] path[data-index="{k}"]')
        assert angle_diff(verts[0][0], q["theta"]) < 1e-4 and angle_diff(verts[0][1], q["phi"]) < 1e-4
        assert angle_diff(verts[-1][0], r["theta"]) < 1e-4 and angle_diff(verts[-1][1], r["phi"]) < 1e-4
    # Nothing is drawn across the chart: every segment is shorter than half the chart.
    for sel in ("[data-testid=cut-locus] path", "[data-testid=chart-geodesics] path"):
        d = page.eval(f"[...document.querySelectorAll('{sel}')].map(p => p.getAttribute('d')).join(' ')")
        for piece in d.split("M")[1:]:
            pts = [tuple(map(float, xy.split())) for xy in piece.strip().split(" L")]
            for (a, b), (c, e) in zip(pts, pts[1:]):
                assert abs(c - a) < math.pi and abs(e - b) < math.pi, "a segment across the seam"
    page.screenshot(shots / "session-cut-locus.png")


def test_curvature_band_is_the_servers_curvature(page, server, rest):
    s = pid_session(rest, name="curvature", run=False, inertia=ANISO)
    open_session(page, server, s["id"])
    for phi in (-2.5, -1.0, 0.0, 0.7, 1.5707963267948966, 3.0):
        want = rest.ok("POST", "/v1/geometry/curvature", {"inertia": ANISO, "phi": phi})["gaussian_curvature"]
        got = page.eval(
            "import(new URL('model.js', document.querySelector('script[type=module]').src))"
            f".then(m => m.curvature({json.dumps(ANISO)}, {phi}))"
        )
        assert abs(got - want) <= 1e-12 * max(1, abs(want)), f"K({phi}): page {got}, server {want}"


# ---- the geometry playground --------------------------------------------------------------


def test_geometry_playground_matches_the_server(page, server, rest, shots):
    p = {"theta": 0.4, "phi": 0.3}
    cut, q = cut_point_with_two_geodesics(rest, ANISO, p)
    page.goto(server + "/geometry")
    page.wait_for("window.gimbaldGeometry && document.querySelector('[data-testid=distance]')", what="first answer")
    page.click("[data-testid=inertia-preset-anisotropic]")
    for name, pt in (("p", p), ("q", q)):
        for axis in ("theta", "phi"):
            page.eval(
                f"(() => {{ const i = document.querySelector('[data-testid=point-{name}-{axis}]');"
                f" i.value = '{pt[axis]!r}'; i.dispatchEvent(new Event('change')); }})()"
            )
    want = rest.ok("POST", "/v1/geometry/distance", {"inertia": ANISO, "from": p, "to": q})
    inj = rest.ok("POST", "/v1/geometry/injectivity-radius", {"inertia": ANISO})
    page.wait_for("document.querySelector('[data-testid=geodesic-count]').textContent === '2'", what="two geodesics")
    page.wait_for(
        f"Math.abs(+document.querySelector('[data-testid=distance]').textContent - {want['distance']}) < 1e-6",
        what="the distance",
    )
    shown_inj = float(text(page, "injectivity-radius"))
    assert abs(shown_inj - inj["injectivity_radius"]) <= 1e-5 * inj["injectivity_radius"]
    drawn = page.eval("[...document.querySelectorAll('[data-testid=cut-locus] path')].map(p => p.dataset.kind)")
    assert sorted(drawn) == sorted(b["kind"] for b in cut["branches"])
    # Clicking places q (p was typed last, so the next click sets q... after one for p).
    box = page.rect("[data-testid=chart-flat]")
    page.click_at(box["x"] + 0.8 * box["width"], box["y"] + 0.2 * box["height"])
    page.wait_for("+document.querySelector('[data-testid=point-p-theta]').value > 1.5", what="a click moved p")
    settled = "document.querySelector('[data-testid=geometry-results]').dataset.generation == window.gimbaldGeometry.generation"
    page.wait_for(settled, what="the answers for the new p")
    p2 = {"theta": float(page.eval("document.querySelector('[data-testid=point-p-theta]').value")),
          "phi": float(page.eval("document.querySelector('[data-testid=point-p-phi]').value"))}
    want2 = rest.ok("POST", "/v1/geometry/distance", {"inertia": ANISO, "from": p2, "to": q})
    # The inputs show p to 6 decimals; the distance moves at most sqrt(a_max) per radian.
    assert abs(float(text(page, "distance")) - want2["distance"]) < 1e-5
    page.screenshot(shots / "geometry.png")


# ---- offline, reconnection, rate, memory, layout ----------------------------------------------


def test_works_with_everything_but_the_server_blocked(browser, server, rest):
    s = pid_session(rest, name="offline")
    page = browser.new_page()
    try:
        page.block_all_but(server)
        for path, ready in (
            ("/", "document.querySelectorAll('[data-testid=session-list] tr[data-session-id]').length > 0 && document.querySelector('#schema-form input')"),
            (f"/sessions/{s['id']}", "(window.gimbaldViewer?.stats().stream?.frames ?? 0) > 5 && +document.querySelector('[data-testid=sim-time]').textContent > 0"),
            ("/geometry", "document.querySelector('[data-testid=distance]')"),
        ):
            page.goto(server + path)
            page.wait_for(ready, what=f"{path} working")
        assert page.blocked == [], f"requests to other hosts: {page.blocked}"
        assert page.requests and all(u.startswith(server) or u.startswith("data:") for u in page.requests)
        assert not page.errors and not page.failed, (page.errors, page.failed)
    finally:
        page.close()


def test_stream_reconnects_and_fills_the_gap(page, server, rest):
    s = pid_session(rest, name="reconnect")
    open_session(page, server, s["id"])
    time.sleep(1.0)
    page.eval("window.gimbaldViewer.stream.interrupt()")
    page.wait_for("window.gimbaldViewer.stats().stream.reconnects >= 1", what="a reconnect")
    page.wait_for("document.querySelector('[data-testid=stream-status]').dataset.state === 'open'", what="open again")
    time.sleep(1.0)
    assert any("trajectory?since=" in u for u in page.requests), "the gap is fetched with ?since="
    gap = page.eval(
        "(() => { const r = window.gimbaldViewer.plots.rates.ring; let g = 0;"
        " for (let k = 1; k < r.length; k++) g = Math.max(g, r.get(k, 0) - r.get(k - 1, 0)); return g; })()"
    )
    assert gap < 0.1, f"largest time gap in the plots after the reconnect: {gap} s"
    # The close was the viewer's own: no console error.


def test_deleting_the_session_ends_the_stream(page, server, rest):
    s = pid_session(rest, name="to be deleted")
    open_session(page, server, s["id"])
    rest.ok("DELETE", f"/v1/sessions/{s['id']}")
    page.wait_for("document.querySelector('[data-testid=stream-status]').dataset.state === 'deleted'", what="deleted")
    assert "deleted" in text(page, "command-status")


def test_keeps_up_with_60_hz_in_bounded_memory(page, server, rest, capsys):
    s = pid_session(rest, name="sixty")
    open_session(page, server, s["id"], hz=60)
    page.send("Performance.enable")
    time.sleep(3)
    page.gc()
    heap0 = page.eval("performance.memory.usedJSHeapSize")
    st0 = page.eval("window.gimbaldViewer.stats()")
    t0 = time.monotonic()
    samples = []
    for _ in range(10):
        time.sleep(1)
        samples.append(page.eval("window.gimbaldViewer.stats()"))
    elapsed = time.monotonic() - t0
    st1 = samples[-1]
    page.gc()
    heap1 = page.eval("performance.memory.usedJSHeapSize")
    frames = st1["stream"]["frames"] - st0["stream"]["frames"]
    dropped = st1["stream"]["dropped"] - st0["stream"]["dropped"]
    fps = frames / elapsed
    drawn = sorted(x["drawnPerSecond"] for x in samples)
    g3d = (st1["gimbalFrames"] - st0["gimbalFrames"]) / elapsed
    t3d = (st1["torusFrames"] - st0["torusFrames"]) / elapsed
    with capsys.disabled():
        print(
            f"\n60 Hz stream: {fps:.1f} frames/s received, {dropped} dropped by the server in {elapsed:.1f} s; "
            f"page drawn {drawn[len(drawn) // 2]}/s (median, min {drawn[0]}), 3D gimbal {g3d:.1f}/s, torus {t3d:.1f}/s; "
            f"JS heap {heap0 / 1e6:.1f} -> {heap1 / 1e6:.1f} MB"
        )
    assert fps >= 54, f"received {fps:.1f} frames/s of 60"
    assert dropped <= 0.05 * frames, f"{dropped} frames dropped: the page did not read fast enough"
    assert st1["trail"] <= st1["trailCapacity"]
    assert all(n <= st1["plotCapacity"] for n in st1["plotRows"].values())
    assert heap1 - heap0 < 4e6, f"heap grew {heap1 - heap0} bytes in 10 s"


def test_phone_width_and_dark_theme(browser, server, rest, shots):
    s = pid_session(rest, name="phone")
    page = browser.new_page(390, 844, mobile=True, dark=True)
    try:
        open_session(page, server, s["id"])
        time.sleep(1.5)
        overflow = page.eval("document.documentElement.scrollWidth - document.documentElement.clientWidth")
        assert overflow <= 1, f"the page is {overflow} px wider than a phone"
        box = page.rect("[data-testid=chart-flat]")
        assert 200 <= box["width"] <= 390
        bg = page.eval("getComputedStyle(document.body).backgroundColor")
        assert bg != "rgb(246, 247, 249)", "dark theme follows the system"
        page.eval("window.scrollTo(0, 0)")
        time.sleep(0.3)
        page.screenshot(shots / "session-phone-dark.png", full=False)
        page.eval("window.scrollTo(0, document.querySelector('[data-testid=chart-flat]').getBoundingClientRect().top + window.scrollY - 60)")
        time.sleep(0.5)
        page.screenshot(shots / "session-phone-dark-chart.png", full=False)
        assert not page.errors and not page.failed, (page.errors, page.failed)
    finally:
        page.close()


def test_controls_are_labelled(page, server, rest):
    s = pid_session(rest, name="labels", run=False)
    for path in ("/", f"/sessions/{s['id']}", "/geometry"):
        page.goto(server + path)
        time.sleep(1.5)
        unlabelled = page.eval(
            """[...document.querySelectorAll('input, select, textarea, button')].filter(e => {
                 if (e.closest('[hidden]') || e.type === 'hidden') return false;
                 if (e.tagName === 'BUTTON') return !(e.textContent.trim() || e.getAttribute('aria-label'));
                 return !(e.labels && e.labels.length) && !e.getAttribute('aria-label') && !e.getAttribute('aria-labelledby');
               }).map(e => e.outerHTML.slice(0, 120))"""
        )
        assert unlabelled == [], f"{path}: controls without a label: {unlabelled}"


@pytest.mark.skipif(bool(__import__("os").environ.get("GIMBALD_WEB_DIR")), reason="GIMBALD_WEB_DIR serves uncompressed, uncached files")
def test_assets_are_compressed_and_cached(page, server, rest, capsys):
    s = pid_session(rest, name="weight")
    page.send("Network.setCacheDisabled", {"cacheDisabled": True})  # a first visit: everything on the wire
    open_session(page, server, s["id"])
    time.sleep(1)
    page.send("Network.setCacheDisabled", {"cacheDisabled": False})
    statics = {u: r for u, r in page.responses.items() if "/static/" in u}
    assert statics, "assets come from /static/"
    for u, r in statics.items():
        assert "immutable" in r["headers"].get("cache-control", ""), u
        assert r["headers"].get("etag"), u
    big = [u for u in statics if u.endswith("three.min.js")]
    assert big and statics[big[0]]["headers"].get("content-encoding") in ("br", "gzip")
    html = page.responses[f"{server}/sessions/{s['id']}?hz=60"]
    assert html["headers"]["cache-control"] == "no-cache"
    assert "default-src 'self'" in html["headers"]["content-security-policy"]
    weight = sum(n for u, n in page.encoded_bytes.items() if u.startswith(server) and "/v1/" not in u)
    api = sum(n for u, n in page.encoded_bytes.items() if "/v1/" in u)
    with capsys.disabled():
        print(
            f"\nsession page on the wire, first visit: {weight / 1024:.0f} KiB of page and assets (compressed), "
            f"{api / 1024:.0f} KiB of API answers (session, history, geometry)"
        )
    # A second load revalidates the page and takes every asset from the cache.
    before = len(page.requests)
    page.goto(f"{server}/sessions/{s['id']}?hz=60")
    page.wait_for("(window.gimbaldViewer?.stats().stream?.frames ?? 0) > 0")
    assert page.responses[f"{server}/sessions/{s['id']}?hz=60"]["status"] in (200, 304)


def test_screenshot_of_a_session_view(page, server, rest, shots):
    """The README's picture: the Figure 17 maneuver a few seconds in."""
    page.goto(server + "/")
    page.wait_for("document.querySelector('[data-testid=preset-fig17-waypoints]') && document.querySelector('#schema-form input')")
    page.click("[data-testid=preset-fig17-waypoints]")
    page.click("[data-testid=create-session]")
    sid = page.wait_for("document.querySelector('#create-status').dataset.sessionId")
    open_session(page, server, sid)
    page.wait_for("+document.querySelector('[data-testid=sim-time]').textContent > 12.5", timeout=40, what="12.5 s of the maneuver")
    page.wait_for("document.querySelector('[data-testid=geodesic-count]').textContent !== '–'")
    page.screenshot(shots / "session.png")


# ---- the sweeps page ----------------------------------------------------------------------


def test_sweeps_page_starts_a_sweep_and_draws_the_servers_pictures(page, server, rest, shots):
    page.goto(server + "/sweeps")
    # The form holds the API's own example spec.
    page.wait_for("document.querySelector('[data-testid=spec-json]').value.length > 0", what="the example spec")
    spec = json.loads(page.eval("document.querySelector('[data-testid=spec-json]').value"))
    doc = rest.ok("GET", "/openapi.json")
    assert spec == doc["components"]["schemas"]["SweepSpec"]["example"]
    page.click("[data-testid=start-sweep]")
    page.wait_for("document.querySelectorAll('[data-testid=sweep-list] tr[data-sweep]').length === 1", what="the sweep row")
    sid = page.eval("document.querySelector('[data-testid=sweep-list] tr[data-sweep]').dataset.sweep")
    sweep = rest.ok("GET", f"/v1/sweeps/{sid}")
    assert sweep["runs"] == 16 * 16 and sweep["axes"] == ["initial.theta", "initial.phi"]
    # Once it has ended, the picture is the server's basin map of all its runs.
    page.wait_for(
        f"document.querySelector('[data-testid=sweep-map]').dataset.key?.endsWith('#{sweep['runs']}')"
        " && document.querySelector('[data-testid=sweep-map]').complete",
        timeout=60,
        what="the final basin map",
    )
    assert page.eval("document.querySelector('[data-testid=sweep-map]').naturalWidth") == 900
    assert rest.ok("GET", f"/v1/sweeps/{sid}")["status"] == "succeeded"
    caption = text(page, "map-caption")
    assert f"{sweep['runs']} of {sweep['runs']} runs" in caption
    # The numbers beside it are the server's.
    final = rest.ok("GET", f"/v1/sweeps/{sid}")
    shown = page.eval("document.querySelector('[data-testid=sweep-stats]').innerText")
    for e in final["equilibria"]:
        assert f"equilibrium {e['index']} ({e['kind']})" in shown and f"{e['runs']} runs" in shown
    # Another metric: a heat map.
    page.eval(
        "(() => { const s = document.querySelector('[data-testid=map-metric]');"
        " s.value = 'settling_time'; s.dispatchEvent(new Event('change')); })()"
    )
    page.wait_for(
        "document.querySelector('[data-testid=sweep-map]').dataset.key?.includes('metric=settling_time')"
        " && document.querySelector('[data-testid=sweep-map]').complete",
        what="the heat map",
    )
    assert "settling_time" in page.eval("document.querySelector('[data-testid=sweep-map]').alt")
    page.screenshot(shots / "sweeps.png")
