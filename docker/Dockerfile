# syntax=docker/dockerfile:1
# Multi-stage build of gimbald. Build context: the repository root
#   docker build -f docker/Dockerfile -t gimbald .

# --- build stage: the pinned toolchain, the locked release build CI also runs ---
FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src ./src
COPY benches ./benches
RUN cargo build --release --locked --bin gimbald

# --- runtime stage: slim base, non-root ---
FROM debian:bookworm-slim AS runtime
RUN apt-get update \
    && apt-get install -y --no-install-recommends curl ca-certificates \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --no-create-home --shell /usr/sbin/nologin gimbald \
    && mkdir -p /var/lib/gimbald \
    && chown 10001:10001 /var/lib/gimbald
COPY --from=build /src/target/release/gimbald /usr/local/bin/gimbald
USER 10001:10001
# Sessions live in the embedded store in /var/lib/gimbald: mount a volume there so they
# survive the container (or set GIMBALD_DATABASE_URL to use PostgreSQL instead).
ENV GIMBALD_LISTEN=0.0.0.0:8080 \
    GIMBALD_DATA_DIR=/var/lib/gimbald \
    GIMBALD_LOG=gimbald=info,tower_http=info
VOLUME ["/var/lib/gimbald"]
EXPOSE 8080
HEALTHCHECK --interval=10s --timeout=3s --start-period=5s --retries=3 \
    CMD ["curl", "-fsS", "http://127.0.0.1:8080/healthz"]
# SIGTERM checkpoints every running session and closes the store cleanly.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/gimbald"]
