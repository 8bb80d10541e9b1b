# syntax=docker/dockerfile:1
# gearbox-diag: build the release binary, then run it as a non-root user on a slim Debian.
#
#   docker build -t gearbox-diag .                    # podman: add --format docker (HEALTHCHECK)
#   docker run --rm -p 8080:8080 -e GEARBOX_ADMIN_TOKEN=change-me \
#       -v gearbox-models:/var/lib/gearbox-diag/models gearbox-diag
#
# The user is 10001:10001 (user and group `gearbox`): a bind-mounted model directory must be
# writable by it (`chown 10001:10001 DIR`); with the admin API on, the server refuses to start
# otherwise. scripts/container-test builds and checks this image.
#
# Configuration is by environment variable (docs/api.md has the table); the default model is
# compiled into the binary, so the image serves without a volume. Retrained versions and the
# `active` pointer live in GEARBOX_MODEL_DIR: mount a volume there to keep them.

FROM rust:1.95-slim-bookworm AS build
# Debian's package versions are not pinned: a pin breaks the build at the next security update.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends pkg-config libfontconfig1-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# The cache mounts keep the registry and the dependency builds between image builds. The image
# gets no debug info and a stripped binary (about 65 MB less); local release builds keep
# `debug = 1` from Cargo.toml for profiling.
ENV CARGO_PROFILE_RELEASE_DEBUG=0 \
    CARGO_PROFILE_RELEASE_STRIP=symbols
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin gearbox-diag \
 && cp target/release/gearbox-diag /usr/local/bin/gearbox-diag

FROM debian:bookworm-slim
# libfontconfig1: the plotting code (PNG output of the CLI) links it.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends libfontconfig1 \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 gearbox \
 && useradd --system --uid 10001 --gid 10001 --home-dir /var/lib/gearbox-diag --create-home gearbox \
 && mkdir -p /var/lib/gearbox-diag/models \
 && chown -R 10001:10001 /var/lib/gearbox-diag
COPY --from=build /usr/local/bin/gearbox-diag /usr/local/bin/gearbox-diag
# The default model and the recipe that trained it, for reference (the binary embeds the model).
COPY models/ /usr/share/gearbox-diag/models/
# GEARBOX_SHUTDOWN_TIMEOUT_S: docker stops with SIGKILL 10 s after SIGTERM (podman likewise), so
# the server gives in-flight requests 8 s; raise both together (`--stop-timeout`, Kubernetes'
# terminationGracePeriodSeconds) above GEARBOX_DRAIN_DELAY_S + GEARBOX_SHUTDOWN_TIMEOUT_S.
ENV GEARBOX_ADDR=0.0.0.0:8080 \
    GEARBOX_ADDR_FILE=/tmp/gearbox-diag.addr \
    GEARBOX_SHUTDOWN_TIMEOUT_S=8 \
    GEARBOX_MODEL_DIR=/var/lib/gearbox-diag/models \
    GEARBOX_LOG_FORMAT=json \
    RUST_LOG=info
USER 10001:10001
WORKDIR /var/lib/gearbox-diag
VOLUME ["/var/lib/gearbox-diag/models"]
EXPOSE 8080
STOPSIGNAL SIGTERM
# No curl in the image: bash's /dev/tcp speaks enough HTTP for a liveness probe. The port is the
# one the server bound, read from GEARBOX_ADDR_FILE, so `serve --addr` or -e GEARBOX_ADDR=... move
# the probe with it (an unspecified host, 0.0.0.0 or [::], is probed on 127.0.0.1).
HEALTHCHECK --interval=15s --timeout=3s --start-period=5s --retries=3 \
  CMD ["bash", "-c", "read -r a < \"$GEARBOX_ADDR_FILE\" && h=${a%:*} && h=${h#[} && h=${h%]} && case $h in 0.0.0.0|::) h=127.0.0.1;; esac && exec 3<>/dev/tcp/$h/${a##*:} && printf 'GET /health HTTP/1.0\\r\\n\\r\\n' >&3 && head -n 1 <&3 | grep -q ' 200 '"]
ENTRYPOINT ["gearbox-diag"]
CMD ["serve"]
