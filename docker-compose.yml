# fsi-cosim: MBS server and SPH worker as two containers of one image.
#
# The mock peers (protocol.mock_server / protocol.mock_worker) run here until the real
# `mbs-server run` / `sph-worker` commands land; then only the two `command:` lines change.
#
# Run (Compose v2 plugin; with the standalone v1 binary write `docker-compose`):
#
#   docker compose up --build --abort-on-container-exit --exit-code-from server
#
# `--abort-on-container-exit` stops both services when either exits; `--exit-code-from server`
# makes the command's exit status the server's (0: all replies valid). Outputs land in
# ./results on the host (created by the engine if missing; the image's user has uid 1000).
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
      python -m protocol.mock_server --bind tcp://0.0.0.0:5555 --steps 200 --wait 120
    expose:
      - "5555"

  worker:
    <<: *cosim
    command: python -m protocol.mock_worker --connect tcp://server:5555
    depends_on:
      - server
