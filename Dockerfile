# swpd in a container: a build stage with the Rust toolchain, a runtime stage with only what
# swpd needs to run (docs/deploy.md).
#
#   docker build -t swpd .
#   docker run --rm -p 50051:50051 -p 9090:9090 -e SWPD_TOKEN=s3cret swpd
#   docker run --rm --gpus all -e NVIDIA_DRIVER_CAPABILITIES=compute,graphics,utility … swpd   # NVIDIA
#
# The runtime image has the Vulkan loader and Mesa, so without a GPU (or without the NVIDIA
# container toolkit) swpd runs its scenes on the CPU backend (`backend = "auto"` takes a
# hardware GPU only) and `--backend gpu` can still use lavapipe.

FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
# The x86-64-v3 target of .cargo/config.toml (AVX2) is what the CPU backend's SIMD lanes are
# built for; a fleet of older CPUs builds with --build-arg BASELINE_CPU=1 (four SSE lanes).
ARG BASELINE_CPU=""
RUN if [ -n "$BASELINE_CPU" ]; then export RUSTFLAGS="-C target-cpu=x86-64"; fi \
    && cargo build --release --locked --bin swpd --bin swp \
    && strip target/release/swpd target/release/swp

FROM debian:bookworm-slim AS runtime
# libvulkan1: the Vulkan loader wgpu opens; mesa-vulkan-drivers: lavapipe, the software
# device; the NVIDIA driver's Vulkan ICD comes from the host through the container toolkit.
RUN apt-get update \
    && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
        libvulkan1 mesa-vulkan-drivers ca-certificates \
    && rm -rf /var/lib/apt/lists/*
# The NVIDIA container toolkit mounts the driver's libraries for the capabilities named here:
# Vulkan needs `graphics` besides `compute`. Which GPUs a container gets is the runtime's
# choice (`--gpus`, the Kubernetes device plugin), not the image's.
ENV NVIDIA_DRIVER_CAPABILITIES=compute,graphics,utility \
    XDG_RUNTIME_DIR=/tmp
RUN useradd --system --uid 10001 --home-dir /var/lib/swpd --create-home swpd \
    && mkdir -p /etc/swpd \
    && printf 'listen = "0.0.0.0:50051"\nmetrics_listen = "0.0.0.0:9090"\ndemo = ""\n[snapshots]\ndir = "/var/lib/swpd"\nrestore = true\n' > /etc/swpd/swpd.toml
COPY --from=build /src/target/release/swpd /src/target/release/swp /usr/local/bin/
USER 10001:10001
VOLUME ["/var/lib/swpd"]
EXPOSE 50051 9090
# Listening beyond loopback needs a token: give SWPD_TOKEN (a Kubernetes Secret, say).
ENTRYPOINT ["/usr/local/bin/swpd", "--config", "/etc/swpd/swpd.toml"]
