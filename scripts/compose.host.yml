# Override of docker-compose.yml for an engine without a bridge network (dockerd --bridge=none,
# as scripts/compose_run.sh starts it): both containers share the host's network, the server
# binds loopback only and the worker connects to 127.0.0.1, so no traffic leaves loopback.
#
#   docker-compose -f docker-compose.yml -f scripts/compose.host.yml up \
#       --abort-on-container-exit --exit-code-from server
#
# FSIC_CASES (default ./cases) is mounted at /work/cases-run and FSIC_CASE names the case there
# (default demo_cell_channel.yaml): scripts/compose_run.sh puts a shortened copy of the demo
# case there. FSIC_PORT (default 5555) is the loopback port. The link uses the CURVE keys of
# docker-compose.yml's secrets (FSIC_KEYS, default ./keys) although it stays on loopback, so
# that the run checks the keys as the two-network set-up uses them.
version: "3.8"

services:
  server:
    network_mode: host
    volumes:
      - ${FSIC_CASES:-./cases}:/work/cases-run:ro
    command: >-
      mbs-server run /work/cases-run/${FSIC_CASE:-demo_cell_channel.yaml}
      --bind tcp://127.0.0.1:${FSIC_PORT:-5555} --keys /run/secrets/fsic-keys --wait 120
      -o /work/results/demo_cell_channel.h5

  worker:
    network_mode: host
    command: >-
      sph-worker --connect tcp://127.0.0.1:${FSIC_PORT:-5555} --keys /run/secrets/fsic-keys
      --outdir /work/results/fluid
