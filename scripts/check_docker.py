#!/usr/bin/env python3
"""Check docker/Dockerfile with Docker's own parser (PyPI `dockerfile`) and docker/compose.yaml
with a YAML parser: the checks that can be made without a Docker engine."""
import sys

import dockerfile
import yaml

cmds = dockerfile.parse_file("docker/Dockerfile")
froms = [c for c in cmds if c.cmd == "FROM"]
errors = []
if len(froms) < 2:
    errors.append("expected a multi-stage build (>= 2 FROM)")
if not any("rust:1.95" in c.value[0] for c in froms):
    errors.append("build stage must use the pinned toolchain rust:1.95")
runs = " ".join(" ".join(c.value) for c in cmds if c.cmd == "RUN")
if "cargo build --release --locked" not in runs:
    errors.append("build stage must run the locked release build")
users = [c for c in cmds if c.cmd == "USER"]
if not users or users[-1].value[0].split(":")[0] in ("0", "root"):
    errors.append("runtime stage must run as a non-root user")
if not any(c.cmd == "HEALTHCHECK" and "healthcheck" in " ".join(c.value) for c in cmds):
    errors.append("HEALTHCHECK must run `gimbald healthcheck`")
if "curl" in runs:
    errors.append("the runtime image needs no curl (the binary checks its own health)")
if not any(c.cmd == "LABEL" and "org.opencontainers.image" in " ".join(c.value) for c in cmds):
    errors.append("OCI labels missing")
run_flags = " ".join(" ".join(c.flags) for c in cmds if c.cmd == "RUN")
if "--mount=type=cache" not in run_flags:
    errors.append("the build should use BuildKit cache mounts")
import os
if not os.path.exists(".dockerignore") or "target/" not in open(".dockerignore").read():
    errors.append(".dockerignore must keep target/ out of the build context")
envs = " ".join(" ".join(c.value) for c in cmds if c.cmd == "ENV")
if "0.0.0.0:8080" not in envs:
    errors.append("must listen on 0.0.0.0 inside the container")
if "GIMBALD_DATA_DIR /var/lib/gimbald" not in envs and "GIMBALD_DATA_DIR=/var/lib/gimbald" not in envs:
    errors.append("the store must live in /var/lib/gimbald (GIMBALD_DATA_DIR)")
if not any(c.cmd == "VOLUME" and "/var/lib/gimbald" in " ".join(c.value) for c in cmds):
    errors.append("/var/lib/gimbald must be a VOLUME")
compose = yaml.safe_load(open("docker/compose.yaml"))
svc = compose["services"]["gimbald"]
if svc["build"]["dockerfile"] != "docker/Dockerfile":
    errors.append("compose must build docker/Dockerfile")
if not any(str(v).endswith(":/var/lib/gimbald") for v in svc.get("volumes", [])):
    errors.append("compose must mount a volume on /var/lib/gimbald")
if not all(str(p).startswith("127.0.0.1:") for p in svc.get("ports", [])):
    errors.append("compose must publish on loopback only")
if "ALL" not in svc.get("cap_drop", []):
    errors.append("compose must drop every capability")
if "no-new-privileges:true" not in svc.get("security_opt", []):
    errors.append("compose must set no-new-privileges")
if "mem_limit" not in svc:
    errors.append("compose must limit memory")
for e in errors:
    print("docker check:", e, file=sys.stderr)
print(f"docker/Dockerfile: {len(cmds)} instructions, {len(froms)} stages; compose: ok" if not errors else "")
sys.exit(1 if errors else 0)
