# docker compose -f docker/compose.yaml up --build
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
    read_only: true
    restart: unless-stopped
    stop_grace_period: 10s
