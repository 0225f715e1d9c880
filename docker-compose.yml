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
# makes the command's exit status the server's. Results land in ./results on the host
# (created by the engine if missing; the image's user has uid 1000).
version: "3.8"

x-cosim: &cosim
  build: .
  image: fsi-cosim:latest
  init: true
  restart: "no"
  volumes:
    - ./results:/work/results

services:
  server:
    <<: *cosim
    command: >-
      mbs-server run /work/cases/demo_cell_channel.yaml --bind tcp://0.0.0.0:5555
      --wait 120 -o /work/results/demo_cell_channel.h5
    expose:
      - "5555"

  worker:
    <<: *cosim
    command: sph-worker --connect tcp://server:5555 --outdir /work/results/fluid
    depends_on:
      - server
