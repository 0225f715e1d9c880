# fsi-cosim: MBS server and SPH worker as two containers of one image.
#
# The server runs a case from cases/ (copied into the image at /work/cases) and waits for the
# worker, which connects to it by the service name: the README's demo (a fixed cell in an SPH
# channel flow), the server in one container and the SPH fluid in the other.
#
# Run (Compose v2 plugin; with the standalone v1 binary write `docker-compose`):
#
#   docker compose up --build --abort-on-container-exit --exit-code-from server
#
# `--abort-on-container-exit` stops both services when either exits; `--exit-code-from server`
# makes the command's exit status the server's. Results land in ./results on the host (or in
# $FSIC_RESULTS), written by uid:gid $FSIC_UID:$FSIC_GID (default 1000:1000, the image's user):
# the folder must be writable by that user, e.g. `mkdir -p results` and
# `FSIC_UID=$(id -u) FSIC_GID=$(id -g) docker compose up ...` to own what is written.
#
# This file uses the engine's default (bridge) network, where the server binds all interfaces
# of its container. On an engine without a bridge network (dockerd --bridge=none) add
# `-f scripts/compose.host.yml`: host networking, loopback only; scripts/compose_run.sh runs
# the demo that way (docs/containers.md).
version: "3.8"

x-cosim: &cosim
  build:
    context: .
    args:
      BASE_IMAGE: ${FSIC_BASE_IMAGE:-python:3.11-slim}
  image: fsi-cosim:latest
  init: true
  restart: "no"
  user: "${FSIC_UID:-1000}:${FSIC_GID:-1000}"
  volumes:
    - ${FSIC_RESULTS:-./results}:/work/results
  # When one service exits, --abort-on-container-exit stops the other, which may still be
  # finishing: the server writing its summary after BYE, the worker closing its snapshot file
  # (a fraction of a second). SIGWINCH, which both programs ignore, as the stop signal lets
  # each end on its own with its own exit status (one whose peer is gone reports PEER_GONE
  # within its time-out); one that hangs is killed after the grace period: 10 s for the
  # worker, which needs well under a second after BYE; 40 s for the server, which may be
  # waiting out its 30 s peer time-out. Ctrl-C twice kills at once.
  stop_signal: SIGWINCH
  stop_grace_period: 10s

services:
  server:
    <<: *cosim
    command: >-
      mbs-server run /work/cases/demo_cell_channel.yaml --bind tcp://0.0.0.0:5555
      --keys /run/secrets/fsic-keys --wait 120 -o /work/results/demo_cell_channel.h5
    secrets:
      - source: fsic_server_keys
        target: fsic-keys
    expose:
      - "5555"
    stop_grace_period: 40s

  worker:
    <<: *cosim
    command: >-
      sph-worker --connect tcp://server:5555 --keys /run/secrets/fsic-keys
      --outdir /work/results/fluid
    secrets:
      - source: fsic_worker_keys
        target: fsic-keys
    depends_on:
      - server

# The link between the containers crosses a network, so it is authenticated and encrypted
# (CURVE, README "Security"): make the keys once, readable by the containers' user, e.g.
#   docker run --rm --user "${FSIC_UID:-1000}" -v "$PWD/keys:/keys" fsi-cosim:latest \
#       mbs-server keygen /keys
# Each service sees only its own folder, at /run/secrets/fsic-keys.
secrets:
  fsic_server_keys:
    file: ${FSIC_KEYS:-./keys}/server
  fsic_worker_keys:
    file: ${FSIC_KEYS:-./keys}/worker
