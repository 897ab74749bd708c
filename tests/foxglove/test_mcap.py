"""MCAP downloads read back with the official MCAP reader (PyPI `mcap`), against the real server.

Environment (scripts/foxglove_test.sh sets it): GIMBALD_URL, GIMBALD_TOKEN.
"""

from __future__ import annotations

import io
import json
import os
import struct
import urllib.request

from mcap.reader import make_reader

BASE = os.environ["GIMBALD_URL"]
TOKEN = os.environ["GIMBALD_TOKEN"]


def call(method, path, body=None):
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        BASE + path,
        data=data,
        method=method,
        headers={"authorization": f"Bearer {TOKEN}", "content-type": "application/json"},
    )
    with urllib.request.urlopen(req, timeout=60) as r:
        return r.read(), r.headers


def ok(method, path, body=None):
    raw, _ = call(method, path, body)
    return json.loads(raw) if raw else None


def foxglove_channels(session_id):
    """The channels the live endpoint advertises for the session (a bare websocket client: the
    handshake and one advertise message are all this needs)."""
    import base64
    import socket

    host, port = BASE.removeprefix("http://").split(":")
    s = socket.create_connection((host, int(port)), timeout=10)
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET /v1/foxglove?session={session_id} HTTP/1.1\r\nHost: {host}\r\n"
            f"Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            f"Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.websocket.v1\r\n"
            f"Authorization: Bearer {TOKEN}\r\n\r\n"
        ).encode()
    )
    f = s.makefile("rb")
    assert b"101" in f.readline()
    while f.readline() not in (b"\r\n", b""):
        pass

    def frame():
        b0, b1 = f.read(2)
        n = b1 & 0x7F
        if n == 126:
            n = struct.unpack(">H", f.read(2))[0]
        elif n == 127:
            n = struct.unpack(">Q", f.read(8))[0]
        return b0 & 0x0F, f.read(n)

    try:
        while True:
            op, data = frame()
            if op == 1:
                m = json.loads(data)
                if m.get("op") == "advertise" and m["channels"]:
                    return {c["topic"]: c for c in m["channels"]}
    finally:
        s.close()


def pid_session(reference, **extra):
    """A PID session on the article's inertia, RK4 at 1 kHz, tracking `reference`."""
    return ok(
        "POST",
        "/v1/sessions",
        {
            "inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
            "integrator": {"method": "rk4", "dt": 0.001},
            "controller": {"type": "pid", "kp": [4, 4], "ki": [0.5, 0.5], "kd": [4, 4]},
            "reference": reference,
            **extra,
        },
    )


def test_mcap_download_matches_the_json_trajectory_and_the_live_schemas():
    s = pid_session({"type": "setpoint", "theta": 1.0, "phi": 0.5}, history_capacity=20000)
    sid = s["id"]
    try:
        ok("POST", f"/v1/sessions/{sid}/step", {"steps": 3000})
        ok("PUT", f"/v1/sessions/{sid}/reference", {"type": "direction", "azimuth": 0.4, "elevation": 0.3})
        ok("POST", f"/v1/sessions/{sid}/step", {"steps": 7000})
        trajectory = ok("GET", f"/v1/sessions/{sid}/trajectory")
        samples = trajectory["samples"]
        assert len(samples) == 10001
        raw, headers = call("GET", f"/v1/sessions/{sid}/trajectory?format=mcap")
        assert headers["content-type"] == "application/octet-stream"
        assert headers["content-disposition"].endswith('.mcap"')
        print(f"MCAP: {len(raw)} bytes for {len(samples)} samples "
              f"({len(raw) * 10000 / len(samples) / 1e6:.2f} MB per 10,000 samples)")

        reader = make_reader(io.BytesIO(raw))
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {f"/sessions/{sid}/{k}" for k in ("state", "tf", "scene", "events")}
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}

        # Schemas are the ones the live endpoint advertises.
        live = foxglove_channels(sid)
        for topic, c in topics.items():
            schema = summary.schemas[c.schema_id]
            assert c.message_encoding == "json"
            assert schema.encoding == "jsonschema"
            assert schema.name == live[topic]["schemaName"]
            assert schema.data.decode() == live[topic]["schema"]

        state_id = topics[f"/sessions/{sid}/state"].id
        assert summary.statistics.channel_message_counts[state_id] == len(samples)

        states, tfs, events, scenes = [], [], [], []
        last_log_time = -1
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            assert message.log_time >= last_log_time, "log times never go back"
            last_log_time = message.log_time
            assert message.publish_time == message.log_time
            m = json.loads(message.data)
            kind = channel.topic.rsplit("/", 1)[1]
            {"state": states, "tf": tfs, "events": events, "scene": scenes}[kind].append((message.log_time, m))
        assert len(states) == len(samples) == len(tfs)
        for (log_time, m), sample in zip(states, samples):
            # Bit-for-bit: the same JSON numbers as the JSON trajectory.
            assert m == sample
            assert log_time == round(sample["t"] * 1e9)
        assert [e[1]["kind"] for e in events] == ["reference"]
        assert events[0][1]["value"]["type"] == "direction"
        assert abs(events[0][1]["t"] - 3.0) < 1e-9
        # A scene at the start, when the target moved (the new reference), and once a second.
        assert 11 <= len(scenes) <= 14
    finally:
        ok("DELETE", f"/v1/sessions/{sid}")


def test_a_recorded_live_run_reads_back_whole():
    import time

    s = pid_session({"type": "sinusoid", "center": {"theta": 0.0, "phi": 0.3},
                     "amplitude": {"theta": 0.5, "phi": 0.2}, "frequency_hz": {"theta": 0.5, "phi": 0.5}})
    sid = s["id"]
    try:
        rec = ok("POST", f"/v1/sessions/{sid}/recordings")
        ok("POST", f"/v1/sessions/{sid}/run", {"rate": 2.0})
        time.sleep(1.0)
        ok("POST", f"/v1/sessions/{sid}/pause")
        done = ok("POST", f"/v1/recordings/{rec['id']}/stop")
        assert done["status"] == "complete" and done["lost"] == 0
        raw, _ = call("GET", f"/v1/recordings/{rec['id']}/file")
        assert len(raw) == done["bytes"]
        reader = make_reader(io.BytesIO(raw))
        summary = reader.get_summary()
        state = next(c for c in summary.channels.values() if c.topic.endswith("/state"))
        assert summary.statistics.channel_message_counts[state.id] == done["samples"]
        ts = [json.loads(m.data)["t"] for _s, c, m in reader.iter_messages() if c.id == state.id]
        assert len(ts) == done["samples"] >= 1500  # 2 simulated s per wall second, 1 kHz
        assert all(abs((b - a) - 1e-3) < 1e-9 for a, b in zip(ts, ts[1:])), "no gaps"
        assert abs(ts[0] - done["start_t"]) < 1e-12 and abs(ts[-1] - done["end_t"]) < 1e-12
        ok("DELETE", f"/v1/recordings/{rec['id']}")
    finally:
        ok("DELETE", f"/v1/sessions/{sid}")
