"""Command-line options every program of the protocol shares (mbs-server, the workers, the
mock peers): the liveness settings within the protocol's limits, and addresses checked
before any socket is opened.
"""

from __future__ import annotations

import click

from .schema import MAX_HEARTBEAT_MS, MIN_HEARTBEAT_MS
from .transport import normalize_endpoint

#: the longest peer time-out an option takes: a C int of milliseconds (24.8 days), what
#: ZeroMQ's heartbeat options hold
MAX_TIMEOUT_MS = 2**31 - 1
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
            hint = (f"tcp://127.0.0.1:{v} (this host only) or tcp://*:{v} (every interface)"
                    if bind else f"127.0.0.1:{v} (this host) or HOST:{v}")
            raise click.BadParameter(f"{value!r} is a bare port; give an endpoint, such as "
                                     f"{hint}")
        try:
            normalize_endpoint(v, bind=bind)
        except ValueError as exc:
            raise click.BadParameter(str(exc)) from None
        return value

    return check
