# One image for both co-simulation roles (MBS server and SPH worker).
#
#   docker build -t fsi-cosim:latest .
#   docker run --rm fsi-cosim:latest                 # self-contained mock run on loopback
#   docker compose up --abort-on-container-exit      # server and worker as two containers
#
# Build arguments (docs/containers.md):
#   BASE_IMAGE     any image with python3.11 whose `pip` is on PATH; where no registry is
#                  reachable, scripts/compose_run.sh builds fsi-cosim-base:bookworm from Debian
#                  packages (debootstrap) and passes it here
#   PIP_CERT_FILE  a CA bundle inside the build context (path relative to it) that pip must
#                  trust, e.g. the host's when its index is reached through a TLS proxy
#   PIP_INDEX_URL  the package index, where it is not PyPI
ARG BASE_IMAGE=python:3.11-slim
FROM ${BASE_IMAGE}

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    MPLCONFIGDIR=/tmp/matplotlib

# Install the dependencies first, from the project metadata alone (a layer that a change of the
# code leaves cached), then the package (not editable) from a build copy of the repository.
ARG PIP_CERT_FILE=
ARG PIP_INDEX_URL=
COPY pyproject.toml README.md /deps/
# pip's CA bundle when PIP_CERT_FILE is given (otherwise an unused copy of pyproject.toml).
COPY ${PIP_CERT_FILE:-pyproject.toml} /deps/pip-ca
RUN if [ -n "$PIP_CERT_FILE" ]; then export PIP_CERT=/deps/pip-ca; fi \
    && if [ -z "$PIP_INDEX_URL" ]; then unset PIP_INDEX_URL; fi \
    && pip install --no-cache-dir /deps \
    && pip uninstall -y fsi-cosim
COPY . /src
RUN if [ -n "$PIP_CERT_FILE" ]; then export PIP_CERT=/deps/pip-ca; fi \
    && if [ -z "$PIP_INDEX_URL" ]; then unset PIP_INDEX_URL; fi \
    && pip install --no-cache-dir --no-deps /src \
    && rm -rf /src /deps

# The cases the containers run (the package itself is installed above).
COPY cases /work/cases

# Unprivileged runtime user; /work/results is where outputs go (volume in docker-compose.yml).
RUN useradd --create-home --uid 1000 --user-group fsic \
    && mkdir -p /work/results \
    && chown -R fsic:fsic /work
USER fsic
WORKDIR /work

# The server's ZeroMQ ROUTER port (protocol default).
EXPOSE 5555

# Default: the demo case with its embedded local worker; needs nothing outside the image.
CMD ["mbs-server", "run", "/work/cases/demo_cell_channel.yaml", "-o", "/work/results/demo.h5"]
