"""Command-line options every program of the protocol shares (mbs-server, the workers, the
mock peers): the liveness settings within the protocol's limits, addresses checked before
any socket is opened, and the CURVE keys (``--keys``, ``--insecure``:
:func:`security_options`, :func:`link_keys`).
"""

from __future__ import annotations

import sys

import click

from .schema import MAX_HEARTBEAT_MS, MAX_TIMEOUT_MS, MIN_HEARTBEAT_MS
from .security import (
    SERVER_SECRET,
    WORKER_SECRET,
    WORKERS_DIR,
    check_keys_needed,
    load_server_keys,
    load_worker_keys,
)
from .transport import normalize_endpoint

#: --heartbeat-ms and --timeout-ms: HELLO's and WELCOME's limits (protocol.schema), so that a
#: bad value is a usage error (status 2), not a session that fails in HELLO
HEARTBEAT_MS = click.IntRange(MIN_HEARTBEAT_MS, MAX_HEARTBEAT_MS)
TIMEOUT_MS = click.IntRange(MIN_HEARTBEAT_MS, MAX_TIMEOUT_MS)


def address_callback(bind: bool = False):
    """A click callback for ``--connect`` (``bind=False``) or ``--bind``: the address as the
    transport reads it (:func:`~protocol.transport.normalize_endpoint`), or a usage error
    naming the option. A bare port (``5555``) would read as a host named 5555: it is refused
    with the endpoints it may have meant."""

    def check(ctx, param, value):
        if value is None:
            return None
        v = str(value).strip()
        if v.isdigit():
            hint = (
                f"tcp://127.0.0.1:{v} (this host only) or tcp://*:{v} (every interface)"
                if bind
                else f"127.0.0.1:{v} (this host) or HOST:{v}"
            )
            raise click.BadParameter(f"{value!r} is a bare port; give an endpoint, such as {hint}")
        try:
            normalize_endpoint(v, bind=bind)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
        return value

    return check


def security_options(bind: bool):
    """``--keys DIR`` and ``--insecure`` for a server (``bind``) or a worker."""
    keys_help = (
        f"CURVE key folder of the server ({SERVER_SECRET}, {WORKERS_DIR}/*.key: the "
        "workers accepted), made by 'mbs-server keygen DIR' (DIR/server)"
        if bind
        else f"CURVE key folder of the worker ({WORKER_SECRET}, server.key: the server "
        "accepted), made by 'mbs-server keygen DIR' (DIR/worker)"
    )
    insecure_help = (
        "bind an address off this host without keys (unauthenticated, "
        "unencrypted: anyone reaching the port can join)"
        if bind
        else "connect to an address off this host without keys (unauthenticated, "
        "unencrypted: anyone on the path can pose as the server)"
    )

    def deco(f):
        f = click.option("--insecure", is_flag=True, help=insecure_help)(f)
        return click.option(
            "--keys",
            "keys_dir",
            default=None,
            metavar="DIR",
            type=click.Path(file_okay=False),
            help=keys_help,
        )(f)

    return deco


def link_keys(prog: str, endpoint: str, keys_dir: str | None, insecure: bool, *, bind: bool):
    """The keys of a link to ``endpoint`` (None: keyless): loaded from ``keys_dir``, or
    refused (one line naming the option, exit status 2) where the endpoint is off this host
    and neither keys nor ``insecure`` are given; the loud warning of ``insecure`` printed."""
    try:
        ep = normalize_endpoint(endpoint, bind=bind)
        keys = None
        if keys_dir is not None:
            keys = (load_server_keys if bind else load_worker_keys)(keys_dir)
        warning = check_keys_needed(ep, keys, insecure, bind=bind)
    except ValueError as exc:
        sys.stderr.write(f"{prog}: error: {exc}\n")
        raise SystemExit(2) from None
    if warning:
        sys.stderr.write(f"{prog}: {warning}\n")
    return keys
