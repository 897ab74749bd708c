#!/usr/bin/env python3
"""Read gimbald's /metrics with Prometheus's own Python parser (prometheus_client) and check that
the documented families are there and that the counters move as requests are made.

Usage: metrics_check.py BASE_URL TOKEN"""
import json
import sys
import urllib.request

from prometheus_client.parser import text_string_to_metric_families

base, token = sys.argv[1], sys.argv[2]


def call(method, path, body=None):
    req = urllib.request.Request(base + path, method=method,
                                 data=None if body is None else json.dumps(body).encode())
    req.add_header("Authorization", f"Bearer {token}")
    if body is not None:
        req.add_header("Content-Type", "application/json")
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read() or b"null")


def scrape():
    with urllib.request.urlopen(base + "/metrics", timeout=30) as r:
        assert r.headers["Content-Type"].startswith("text/plain"), r.headers["Content-Type"]
        text = r.read().decode()
    samples = {}
    families = set()
    for fam in text_string_to_metric_families(text):
        families.add(fam.name)
        for s in fam.samples:
            samples[(s.name, tuple(sorted(s.labels.items())))] = s.value
    return families, samples


def value(samples, name, **labels):
    return samples.get((name, tuple(sorted(labels.items()))), 0.0)


sid = call("POST", "/v1/sessions", {"inertia": {"iz": 2, "jx": 1, "jy": 4, "jz": 2},
                                     "integrator": {"method": "rk4", "dt": 0.001}})["id"]
families, before = scrape()
route = "/v1/sessions/{id}/step"
for _ in range(5):
    call("POST", f"/v1/sessions/{sid}/step", {"steps": 100})
families, after = scrape()
for want in ["gimbald_http_requests", "gimbald_http_request_duration_seconds", "gimbald_sessions",
             "gimbald_sessions_running", "gimbald_simulated_steps", "gimbald_store_commit_seconds",
             "gimbald_store_commit_entries", "gimbald_process_resident_memory_bytes",
             "gimbald_process_open_fds"]:
    assert want in families, f"no metric family {want}: {sorted(families)}"

d_req = (value(after, "gimbald_http_requests_total", route=route, method="POST", status="200")
         - value(before, "gimbald_http_requests_total", route=route, method="POST", status="200"))
assert d_req == 5, f"step requests counted {d_req}, made 5"
d_steps = value(after, "gimbald_simulated_steps_total") - value(before, "gimbald_simulated_steps_total")
assert d_steps >= 500, f"simulated steps moved by {d_steps}, expected >= 500"
d_commit = (value(after, "gimbald_store_commit_entries_total")
            - value(before, "gimbald_store_commit_entries_total"))
assert d_commit >= 5, f"store entries moved by {d_commit}"
n = value(after, "gimbald_http_request_duration_seconds_count", route=route, method="POST")
assert n >= 5, n
assert value(after, "gimbald_sessions", tenant="default") >= 1
assert value(after, "gimbald_process_resident_memory_bytes") > 1e6
call("DELETE", f"/v1/sessions/{sid}")
print(f"metrics: {len(families)} families parsed by prometheus_client; step requests +{d_req:.0f}, "
      f"simulated steps +{d_steps:.0f}, store entries +{d_commit:.0f}")
