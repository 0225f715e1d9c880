#!/usr/bin/env bash
# A real two-container run: docker-compose brings up the server and the worker containers of
# docker-compose.yml (with scripts/compose.host.yml: host networking, loopback only), which run
# the demo case shortened to FSIC_COMPOSE_END seconds and write the results to a mounted folder;
# then the results file is checked. docs/containers.md describes the recipe.
#
# Stages: install (docker.io, docker-compose, debootstrap where missing; needs root and apt),
# daemon (dockerd --bridge=none --iptables=false --ip-masq=false unless one runs; stopped at
# the end when started here), base (fsi-cosim-base:bookworm from Debian packages, once: cached
# by its tag), build (the project image, pip trusting the host pip's CA bundle), run
# (docker-compose up), check (the HDF5 file: complete, the number of steps, the worker's
# snapshot), cleanup (containers removed). Exit status 0 only if every stage held; otherwise
# one line naming the stage that failed.
#
# Environment: FSIC_COMPOSE_END (case end time, default 2e-5 s: 88 steps), FSIC_COMPOSE_DIR
# (run folder, default results/compose-run), FSIC_BASE_IMAGE (an existing base image to use
# instead of building fsi-cosim-base:bookworm), FSIC_DEBIAN_MIRROR, FSIC_PORT (default 5555),
# FSIC_PIP_CERT (CA bundle for pip; default: the host pip's `cert`).
set -euo pipefail

ROOT=$(cd "$(dirname "$0")/.." && pwd)
cd "$ROOT"

END=${FSIC_COMPOSE_END:-2.0e-5}
RUN_DIR=${FSIC_COMPOSE_DIR:-$ROOT/results/compose-run}
BASE_IMAGE=${FSIC_BASE_IMAGE:-fsi-cosim-base:bookworm}
MIRROR=${FSIC_DEBIAN_MIRROR:-http://deb.debian.org/debian}
PORT=${FSIC_PORT:-5555}
IMAGE=fsi-cosim:latest            # the image name in docker-compose.yml
PROJECT=fsic-compose-run
CA_DIR=.docker-build              # inside the build context; removed at the end
COMPOSE=(docker-compose -p "$PROJECT" -f docker-compose.yml -f scripts/compose.host.yml)
export DOCKER_BUILDKIT=0          # the classic builder: no buildx plugin needed

STAGE=setup
mkdir -p "$RUN_DIR"
STARTED_DOCKERD=
DOCKERD_PID=
ROOTFS=
T0=$(date +%s)
TIMES=()

log() { echo "compose_run: $*" >&2; }
stage() {  # stage NAME: start timing the next stage
    local now
    now=$(date +%s)
    [ "$STAGE" = setup ] || TIMES+=("$STAGE $((now - T_STAGE))s")
    STAGE=$1
    T_STAGE=$now
    log "stage $STAGE"
}
T_STAGE=$T0

cleanup() {
    local rc=$?
    set +e
    if [ "$rc" -ne 0 ]; then
        echo "compose_run: FAILED at stage '$STAGE' (exit $rc); see the output above" >&2
    fi
    if [ -n "$STARTED_DOCKERD" ] || docker info >/dev/null 2>&1; then
        "${COMPOSE[@]}" down --remove-orphans >/dev/null 2>&1
    fi
    rm -rf "$ROOT/$CA_DIR"
    [ -n "$ROOTFS" ] && rm -rf "$ROOTFS"
    if [ -n "$DOCKERD_PID" ]; then
        kill "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 60); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 0.5; done
        kill -0 "$DOCKERD_PID" 2>/dev/null && log "dockerd (pid $DOCKERD_PID) did not stop"
    fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

need_root() {
    [ "$(id -u)" = 0 ] || { log "$1 is missing and installing it needs root"; exit 1; }
}

# --- install ------------------------------------------------------------------------------
stage install
missing=()
command -v dockerd >/dev/null || missing+=(docker.io)
command -v docker-compose >/dev/null || missing+=(docker-compose)
if [ -z "${FSIC_BASE_IMAGE:-}" ] && ! command -v debootstrap >/dev/null; then
    missing+=(debootstrap)   # needed only if the base image is not built yet
fi
if [ ${#missing[@]} -gt 0 ]; then
    need_root "${missing[*]}"
    log "installing ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
        "${missing[@]}" >/dev/null
fi

# --- daemon -------------------------------------------------------------------------------
stage daemon
if ! docker info >/dev/null 2>&1; then
    need_root "a running docker daemon"
    mkdir -p "$RUN_DIR"
    dockerd --bridge=none --iptables=false --ip-masq=false >"$RUN_DIR/dockerd.log" 2>&1 &
    DOCKERD_PID=$!
    STARTED_DOCKERD=1
    log "started dockerd (pid $DOCKERD_PID, log $RUN_DIR/dockerd.log)"
    for _ in $(seq 60); do
        docker info >/dev/null 2>&1 && break
        kill -0 "$DOCKERD_PID" 2>/dev/null || { tail -5 "$RUN_DIR/dockerd.log" >&2; exit 1; }
        sleep 0.5
    done
    docker info >/dev/null 2>&1 || { tail -5 "$RUN_DIR/dockerd.log" >&2; exit 1; }
fi

# --- base ---------------------------------------------------------------------------------
stage base
if docker image inspect "$BASE_IMAGE" >/dev/null 2>&1; then
    log "base image $BASE_IMAGE exists"
elif [ -n "${FSIC_BASE_IMAGE:-}" ]; then
    log "base image $BASE_IMAGE not found"
    exit 1
else
    need_root "the base image $BASE_IMAGE"
    command -v debootstrap >/dev/null || { log "debootstrap is missing"; exit 1; }
    ROOTFS=$(mktemp -d /tmp/fsic-rootfs.XXXXXX)
    log "debootstrap bookworm into $ROOTFS from $MIRROR"
    debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
        bookworm "$ROOTFS" "$MIRROR" >"$ROOTFS.log" 2>&1 \
        || { tail -5 "$ROOTFS.log" >&2; exit 1; }
    rm -f "$ROOTFS.log"
    # pip in a virtual environment on PATH: Debian's python3 refuses system-wide installs.
    chroot "$ROOTFS" /usr/bin/python3 -m venv /opt/venv
    rm -rf "$ROOTFS"/var/cache/apt/archives/*.deb "$ROOTFS"/var/lib/apt/lists/*
    tar -C "$ROOTFS" -c . | docker import \
        --change 'ENV PATH=/opt/venv/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
        --change 'ENV LANG=C.UTF-8' \
        --change 'CMD ["python3"]' \
        - "$BASE_IMAGE" >/dev/null
    rm -rf "$ROOTFS"
    ROOTFS=
    docker run --rm --network none "$BASE_IMAGE" python3 -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version'
fi

# --- build --------------------------------------------------------------------------------
stage build
cert=${FSIC_PIP_CERT:-${PIP_CERT:-}}
if [ -z "$cert" ]; then
    for pip in pip3 "python3 -m pip"; do
        cert=$($pip config get global.cert 2>/dev/null) && break
    done
fi
[ -n "$cert" ] || cert=/etc/ssl/certs/ca-certificates.crt
build_args=(--build-arg "BASE_IMAGE=$BASE_IMAGE")
if [ -f "$cert" ]; then
    mkdir -p "$CA_DIR"
    cp "$cert" "$CA_DIR/pip-ca.crt"
    build_args+=(--build-arg "PIP_CERT_FILE=$CA_DIR/pip-ca.crt")
    log "pip in the build trusts $cert"
fi
if [ -n "${PIP_INDEX_URL:-}" ]; then
    build_args+=(--build-arg "PIP_INDEX_URL=$PIP_INDEX_URL")
fi
docker build --network host "${build_args[@]}" -t "$IMAGE" . >"$RUN_DIR/build.log" 2>&1 \
    || { tail -20 "$RUN_DIR/build.log" >&2; exit 1; }
rm -rf "$CA_DIR"

# --- run ----------------------------------------------------------------------------------
stage run
rm -rf "$RUN_DIR/case" "$RUN_DIR/out"
mkdir -p "$RUN_DIR/case" "$RUN_DIR/out"
case_file=demo_cell_channel.yaml
sed -E "s/^  end: [^ ]+/  end: $END/" "cases/$case_file" >"$RUN_DIR/case/$case_file"
grep -qE "^  end: $END( |$)" "$RUN_DIR/case/$case_file" \
    || { log "cannot set the end time in cases/$case_file"; exit 1; }
if [ "$(id -u)" = 0 ]; then       # the containers run as the image's user, uid 1000
    uid=1000 gid=1000
    chown "$uid:$gid" "$RUN_DIR/out"
else                              # ... or as the invoking user, who owns the folder
    uid=$(id -u) gid=$(id -g)
fi
# the CURVE keys of the link (docker-compose.yml's secrets), made by the image as its user
rm -rf "$RUN_DIR/keys"
mkdir -p "$RUN_DIR/keys"
[ "$(id -u)" = 0 ] && chown "$uid:$gid" "$RUN_DIR/keys"
docker run --rm --network none --user "$uid:$gid" -v "$RUN_DIR/keys:/keys" "$IMAGE" \
    mbs-server keygen /keys >/dev/null || { log "mbs-server keygen failed"; exit 1; }
export FSIC_UID=$uid FSIC_GID=$gid FSIC_RESULTS=$RUN_DIR/out FSIC_CASES=$RUN_DIR/case \
    FSIC_CASE=$case_file FSIC_PORT=$PORT FSIC_BASE_IMAGE=$BASE_IMAGE FSIC_KEYS=$RUN_DIR/keys
timeout 600 "${COMPOSE[@]}" up --no-build --abort-on-container-exit --exit-code-from server

# --- check --------------------------------------------------------------------------------
stage check
worker_rc=$(docker inspect --format '{{.State.ExitCode}}' "${PROJECT}_worker_1")
[ "$worker_rc" = 0 ] || { log "the worker container exited with status $worker_rc"; exit 1; }
docker run --rm -i --network none -v "$RUN_DIR/out:/work/results:ro" -e "END=$END" "$IMAGE" \
    python3 - <<'EOF'
import math
import os
import sys
from pathlib import Path

import h5py

path = Path("/work/results/demo_cell_channel.h5")
if not path.is_file():
    sys.exit(f"{path.name} was not written")
with h5py.File(path, "r") as f:
    attrs = dict(f.attrs)
    steps, times = f["step"][:], f["time"][:]
    snapshots = [s.decode() for s in f["fluid/snapshot_file"][:]]
end = float(os.environ["END"])
expected = math.ceil(end / attrs["dt"] - 1e-9)
problems = []
if not attrs.get("complete"):
    problems.append("the run is not marked complete")
if "sph-worker" not in str(attrs.get("worker")):
    problems.append(f"worker attribute is {attrs.get('worker')!r}")
if len(steps) == 0 or int(steps[-1]) != expected:
    problems.append(f"last step {steps[-1] if len(steps) else None}, expected {expected}")
if not math.isclose(float(times[-1]), end, rel_tol=1e-6):
    problems.append(f"end time {times[-1]}, expected {end}")
for entry in snapshots:
    h5 = Path(entry.split(";")[0])
    if not h5.is_file():
        problems.append(f"the worker's snapshot {h5} is missing")
if problems:
    sys.exit("; ".join(problems))
print(f"compose_run: {path.name}: complete, {int(steps[-1])} steps to t = {times[-1]:.6e} s, "
      f"worker {attrs['worker']!r}, {len(snapshots)} fluid snapshot file(s)")
EOF

# --- cleanup ------------------------------------------------------------------------------
stage cleanup
"${COMPOSE[@]}" down --remove-orphans >/dev/null 2>&1
stage done
log "ok in $(( $(date +%s) - T0 ))s (${TIMES[*]})"
