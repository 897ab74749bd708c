# syntax=docker/dockerfile:1
# Multi-stage build of gimbald. Build context: the repository root (see .dockerignore)
#   docker build -f docker/Dockerfile -t gimbald .
#
# Base images follow Debian stable (trixie). They are named by tag here: no registry is
# reachable from the machines this was written on, so their digests could not be read and
# checked. Pin them before a release with
#   docker buildx imagetools inspect rust:1.95-slim-trixie --format '{{json .Manifest.Digest}}'
# and write the tag as rust:1.95-slim-trixie@sha256:<digest> (likewise for debian:trixie-slim).

# --- build stage: the pinned toolchain, the locked release build CI also runs ---
FROM rust:1.95-slim-trixie AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY assets ./assets
COPY benches ./benches
COPY examples ./examples
# BuildKit cache mounts keep the registry and the target directory between builds, so a
# source edit recompiles gimbald only, not every dependency. The binary is copied out of the
# cached target directory in the same step.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin gimbald \
    && cp target/release/gimbald /usr/local/bin/gimbald

# --- runtime stage: slim base, no shell tools needed, non-root ---
FROM debian:trixie-slim AS runtime
LABEL org.opencontainers.image.title="gimbald" \
      org.opencontainers.image.description="Simulation, control and exact geometry of the double-gimbal mechanism, over HTTP" \
      org.opencontainers.image.licenses="MIT OR Apache-2.0" \
      org.opencontainers.image.source="https://github.com/gimbald/gimbald"
RUN useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin gimbald \
    && mkdir -p /var/lib/gimbald \
    && chown 10001:10001 /var/lib/gimbald
COPY --from=build /usr/local/bin/gimbald /usr/local/bin/gimbald
USER 10001:10001
# Sessions live in the embedded store in /var/lib/gimbald: mount a volume there so they
# survive the container (or set GIMBALD_DATABASE_URL to use PostgreSQL instead). The first
# start writes an admin token to /var/lib/gimbald/admin-token.
ENV GIMBALD_LISTEN=0.0.0.0:8080 \
    GIMBALD_DATA_DIR=/var/lib/gimbald \
    GIMBALD_LOG=gimbald=info,tower_http=info \
    GIMBALD_LOG_FORMAT=json
VOLUME ["/var/lib/gimbald"]
EXPOSE 8080
# The binary checks its own /healthz (no curl in the image).
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["/usr/local/bin/gimbald", "healthcheck"]
# SIGTERM checkpoints every running session and closes the store cleanly (within
# --shutdown-timeout, 10 s by default: keep the orchestrator's grace period above it).
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/gimbald"]
