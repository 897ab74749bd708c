# docker compose -f docker/compose.yaml up --build
# Sessions are kept in the named volume `gimbald-data` (the embedded SQLite store); the first
# start writes an admin token there:
#   docker compose -f docker/compose.yaml exec gimbald cat /var/lib/gimbald/admin-token
# The port is bound to loopback only. To expose it, put a TLS-terminating reverse proxy (Caddy,
# nginx, Traefik) in front and publish the proxy instead; tokens must not cross a network in
# clear text. To keep sessions in PostgreSQL: `--profile postgres` and uncomment
# GIMBALD_DATABASE_URL below.
services:
  gimbald:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: gimbald:latest
    ports:
      - "127.0.0.1:8080:8080"
    environment:
      GIMBALD_LISTEN: "0.0.0.0:8080"
      GIMBALD_MAX_SESSIONS: "256"
      GIMBALD_DATA_DIR: "/var/lib/gimbald"
      # GIMBALD_DATABASE_URL: "postgres://gimbald:gimbald@postgres:5432/gimbald"
    volumes:
      - gimbald-data:/var/lib/gimbald
    read_only: true
    cap_drop:
      - ALL
    security_opt:
      - no-new-privileges:true
    # A history sample costs ~136 bytes: 256 sessions x 10,000 samples is ~350 MB.
    mem_limit: 2g
    cpus: 2
    pids_limit: 256
    restart: unless-stopped
    # Above --shutdown-timeout (10 s), for the final checkpoints.
    stop_grace_period: 15s
  postgres:
    profiles: ["postgres"]
    image: postgres:17
    environment:
      POSTGRES_USER: gimbald
      POSTGRES_PASSWORD: gimbald
      POSTGRES_DB: gimbald
    volumes:
      - postgres-data:/var/lib/postgresql/data
volumes:
  gimbald-data:
  postgres-data:
