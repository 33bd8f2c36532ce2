# A whole hanabi-sad run in containers: the replay server, the learner and any number of
# actors, from one image (deploy/docker/Dockerfile). From the repository root:
#
#   deploy/make_certs.sh ~/hanabi-secrets         # once: TLS certificates and tokens, outside
#   chgrp 10001 ~/hanabi-secrets/*.* && chmod g+r ~/hanabi-secrets/*.*  # the build context;
#                                                 # the image's user (gid 10001) reads them
#                                                 # (ca/, the CA's key, stays the owner's)
#   export HANABI_SECRETS=~/hanabi-secrets
#   HANABI_ACTORS=4 docker-compose -f deploy/docker/docker-compose.yml up --build -d --scale actor=4
#   docker-compose -f deploy/docker/docker-compose.yml logs -f learner
#   curl --cacert ~/hanabi-secrets/ca.pem \
#     -H "Authorization: Bearer $(cat ~/hanabi-secrets/viewer.token)" \
#     https://localhost:7280/status               # the dashboard: https://localhost:7280/#token=...
#   docker-compose -f deploy/docker/docker-compose.yml stop   # SIGTERM: final checkpoints
#
# (`docker compose` (v2) reads the same file.) Settings, from the environment or an .env file
# beside this file, all optional:
#   HANABI_CONFIG       run config inside the image (default deploy/configs/sad_2p_cpu.textproto,
#                       the CPU profile, as deploy/local.sh: Debian's LibTorch is CPU-only and
#                       the paper's 512 x 2 network, deploy/configs/sad_2p.textproto, runs
#                       about ten times slower on a CPU; the image holds deploy/configs/,
#                       rebuild after editing one)
#   HANABI_IMAGE        the image's name (default hanabi-sad:latest)
#   HANABI_REPLAY_SET   extra --set overrides for the replay server, e.g.
#                       replay.checkpoint_interval_s=300
#   HANABI_LEARNER_SET  extra --set overrides for the learner, e.g. learner.max_updates=100000
#                       (replay.capacity, min_size_to_sample and the rate limiter must be the
#                       same on both: the learner refuses a replay whose values differ)
#   HANABI_HTTP_PORT    host port of the learner's HTTP endpoints (default 7280)
#   HANABI_HTTP_BIND    host address it is published on (default 127.0.0.1: this machine only)
#   HANABI_ACTORS       the run's actor slots (actor.num_actors, default 1): give it the
#                       --scale count, and the actors lease the slots of one Ape-X schedule
#   HANABI_SECRETS      the secrets directory (deploy/make_certs.sh); each service mounts
#                       read-only at /secrets only the files it reads (the actors: ca.pem and
#                       actor.token; no service the CA's key), and they then serve TLS and
#                       check tokens on every call. Default ./secrets beside this file: inside the build
#                       context, which .dockerignore keeps out of the image, but make_certs.sh
#                       writes there only with --in_build_context; a directory outside the
#                       repository is safer.
#
# State lives in named volumes: replay-data (the replay checkpoint) and learner-data (run dir
# with metrics and TensorBoard files, and the learner's checkpoints); `up` again resumes from
# them, `down -v` deletes them. The gRPC ports stay inside the compose network; to add actors
# on other machines (deploy/run_actor.sh --secrets DIR, with ca.pem and actor.token), publish
# 7100 and 7200 as well: TLS and the tokens guard them.

x-hanabi: &hanabi
  build:
    context: ../..
    dockerfile: deploy/docker/Dockerfile
  image: ${HANABI_IMAGE:-hanabi-sad:latest}
  # A small init as PID 1 forwards SIGTERM to the service and reaps what it leaves.
  init: true

services:
  replay:
    <<: *hanabi
    command:
      - deploy/run_replay_server.sh
      - --config=${HANABI_CONFIG:-deploy/configs/sad_2p_cpu.textproto}
      - --listen=0.0.0.0:7100
      - --checkpoint=/data/replay/replay.ckpt
      - --secrets=/secrets
      - --set=${HANABI_REPLAY_SET:-}
    # The files it reads, one by one, never the whole directory: its certificate and key, the
    # tokens it accepts, and ca.pem for health_probe run inside it (`docker exec ... health_probe
    # --secrets=/secrets`, as Kubernetes does).
    volumes:
      - ${HANABI_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${HANABI_SECRETS:-./secrets}/server.pem:/secrets/server.pem:ro
      - ${HANABI_SECRETS:-./secrets}/server.key:/secrets/server.key:ro
      - ${HANABI_SECRETS:-./secrets}/actor.token:/secrets/actor.token:ro
      - ${HANABI_SECRETS:-./secrets}/learner.token:/secrets/learner.token:ro
      - ${HANABI_SECRETS:-./secrets}/viewer.token:/secrets/viewer.token:ro
      - replay-data:/data/replay
    restart: unless-stopped
    # The final checkpoint writes and fsyncs every stored episode (up to 2^17: over a gigabyte).
    stop_grace_period: 5m

  learner:
    <<: *hanabi
    command:
      - deploy/run_learner.sh
      - --config=${HANABI_CONFIG:-deploy/configs/sad_2p_cpu.textproto}
      - --listen=0.0.0.0:7200
      - --http=0.0.0.0:7280
      - --replay=replay:7100
      - --run_dir=/data/learner/run
      - --checkpoint_dir=/data/learner/checkpoints
      - --secrets=/secrets
      - --set=actor.num_actors=${HANABI_ACTORS:-1}
      - --set=${HANABI_LEARNER_SET:-}
    volumes:
      - ${HANABI_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${HANABI_SECRETS:-./secrets}/server.pem:/secrets/server.pem:ro
      - ${HANABI_SECRETS:-./secrets}/server.key:/secrets/server.key:ro
      - ${HANABI_SECRETS:-./secrets}/actor.token:/secrets/actor.token:ro
      - ${HANABI_SECRETS:-./secrets}/learner.token:/secrets/learner.token:ro
      - ${HANABI_SECRETS:-./secrets}/viewer.token:/secrets/viewer.token:ro
      - learner-data:/data/learner
    ports:
      - "${HANABI_HTTP_BIND:-127.0.0.1}:${HANABI_HTTP_PORT:-7280}:7280"
    depends_on:
      - replay
    # Exit 0 is a finished run (learner.max_updates); restart only after a failure.
    restart: on-failure
    # It finishes the update in flight (seconds for the paper's network on a CPU), then writes
    # its checkpoint.
    stop_grace_period: 2m

  # Scalable: no container_name and no host ports, so `--scale actor=N` starts N of them. Each
  # leases one of the learner's HANABI_ACTORS slots (renewed while it runs; a stopped actor's
  # slot frees after actor.lease_s), so together they play one Ape-X schedule. Actors beyond
  # HANABI_ACTORS wait for a free slot, saying so in their log.
  actor:
    <<: *hanabi
    command:
      - deploy/run_actor.sh
      - --learner=learner:7200
      - --replay=replay:7100
      - --secrets=/secrets
    # What an actor machine holds: the CA's certificate and the actor's token, nothing more
    # (no server key, no learner or viewer token, no CA key).
    volumes:
      - ${HANABI_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${HANABI_SECRETS:-./secrets}/actor.token:/secrets/actor.token:ro
    depends_on:
      - learner
      - replay
    restart: on-failure
    stop_grace_period: 30s

volumes:
  replay-data:
  learner-data:
