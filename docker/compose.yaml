# docker compose -f docker/compose.yaml up --build
# Sessions are kept in the named volume `gimbald-data` (the embedded SQLite store). To keep them
# in PostgreSQL instead: docker compose -f docker/compose.yaml --profile postgres up --build,
# with GIMBALD_DATABASE_URL below uncommented.
services:
  gimbald:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: gimbald:latest
    ports:
      - "8080:8080"
    environment:
      GIMBALD_LISTEN: "0.0.0.0:8080"
      GIMBALD_MAX_SESSIONS: "256"
      GIMBALD_DATA_DIR: "/var/lib/gimbald"
      # GIMBALD_DATABASE_URL: "postgres://gimbald:gimbald@postgres:5432/gimbald"
    volumes:
      - gimbald-data:/var/lib/gimbald
    read_only: true
    restart: unless-stopped
    # Time for the final checkpoints after SIGTERM.
    stop_grace_period: 10s
  postgres:
    profiles: ["postgres"]
    image: postgres:15
    environment:
      POSTGRES_USER: gimbald
      POSTGRES_PASSWORD: gimbald
      POSTGRES_DB: gimbald
    volumes:
      - postgres-data:/var/lib/postgresql/data
volumes:
  gimbald-data:
  postgres-data:
