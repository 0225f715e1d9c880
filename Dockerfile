# One image for both co-simulation roles (MBS server and SPH worker).
#
#   docker build -t fsi-cosim:latest .
#   docker run --rm fsi-cosim:latest                 # self-contained mock run on loopback
#   docker compose up --abort-on-container-exit      # server and worker as two containers
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# Install the package (not editable) from a build copy of the repository.
COPY . /src
RUN pip install --no-cache-dir /src \
    && rm -rf /src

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
