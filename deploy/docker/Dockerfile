# One image for the three hanabi-sad services (replay_server, learner, actor), built in two
# stages: the build stage installs what deploy/setup.sh installs and builds the services'
# binaries only (no tests, no benchmarks); the runtime stage is Debian 12 with the shared
# libraries those binaries load and nothing else (no compiler, no -dev package, no sources).
# deploy/docker/docker-compose.yml builds and runs it; by hand, from the repository root:
#
#   docker build -f deploy/docker/Dockerfile -t hanabi-sad .
#   docker run --rm hanabi-sad deploy/run_replay_server.sh --help
#
# The base image is debian:12-slim; where no image registry is reachable,
# deploy/docker/base_image.sh makes it from a Debian mirror (debootstrap + docker import).
# The services are started through deploy/run_*.sh (SKIP_SETUP=1 is set: the image is built).
FROM debian:12-slim AS build

WORKDIR /opt/hanabi-sad

# The packages first, in their own layer, so a source change only rebuilds the code.
COPY deploy/setup.sh deploy/setup.sh
RUN SKIP_BUILD=1 SKIP_TEST_PACKAGES=1 deploy/setup.sh && rm -rf /var/lib/apt/lists/*

COPY . .
# ccache has nothing to reuse in a one-off build; keep its cache out of the image.
RUN CCACHE_DISABLE=1 BUILD_TARGETS="replay_server learner evaluate actor health_probe" \
      deploy/setup.sh \
    && deploy/docker/stage_runtime.sh /stage

FROM debian:12-slim

COPY --from=build /stage/runtime-packages /tmp/runtime-packages
RUN apt-get update -q \
    && DEBIAN_FRONTEND=noninteractive xargs -a /tmp/runtime-packages \
         apt-get install -y -q --no-install-recommends \
    && rm -rf /var/lib/apt/lists/* /tmp/runtime-packages

# The services run as an unprivileged user and write only under /data (named volumes in the
# compose file take the ownership of these directories when first created). Its uid and gid
# are fixed, 10001, so Kubernetes (fsGroup) and compose can give it the secrets to read.
RUN groupadd --system --gid 10001 hanabi \
    && useradd --system --uid 10001 --gid hanabi --no-create-home --shell /usr/sbin/nologin hanabi \
    && mkdir -p /data/replay /data/learner \
    && chown hanabi:hanabi /data/replay /data/learner

WORKDIR /opt/hanabi-sad
COPY --from=build /stage/opt/hanabi-sad /opt/hanabi-sad
USER hanabi
ENV SKIP_SETUP=1

# Replay server, learner gRPC, learner HTTP (the dashboard at /, /status, /metrics).
EXPOSE 7100 7200 7280
CMD ["deploy/run_replay_server.sh", "--help"]
