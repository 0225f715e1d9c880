"""Where a worker process runs: the ``--cpus`` and ``--io-cpus`` options of the worker programs.

A fluid step is usually a parallel loop with a static schedule, as long as its slowest
thread: whatever preempts one of its threads (the server's step, a ZeroMQ I/O thread taking
STEP or sending FORCES) delays all of them. ``--cpus`` binds the worker process (and the
threads it starts later, the fluid's included) to a CPU list; ``--io-cpus`` puts the ZeroMQ
I/O thread of its socket on others (:class:`protocol.transport.WorkerSocket`), for instance
the server's core. ``mbs-server run --layout split`` passes both to a local worker
(docs/mbs.md, "Placement").
"""

from __future__ import annotations

import os

import click

from .transport import parse_cpus


def _cpu_list(ctx, param, value):
    if value is None:
        return None
    try:
        return parse_cpus(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


def placement_options(f):
    """Add ``--cpus`` and ``--io-cpus`` (CPU lists such as ``0-6`` or ``0,2``) to a command."""
    f = click.option(
        "--io-cpus",
        default=None,
        metavar="LIST",
        callback=_cpu_list,
        envvar="FSIC_IO_CPUS",
        help="run ZeroMQ's I/O thread on these CPUs (e.g. the server's core), "
        "off the fluid's [env FSIC_IO_CPUS]",
    )(f)
    f = click.option(
        "--cpus",
        default=None,
        metavar="LIST",
        callback=_cpu_list,
        envvar="FSIC_WORKER_CPUS",
        help="run on these CPUs only (e.g. 0-6), with one fluid thread on each "
        "unless NUMBA_NUM_THREADS is set [env FSIC_WORKER_CPUS]",
    )(f)
    return f


def bind_threads(cpus) -> None:
    """Bind every thread of this process to ``cpus`` (threads started later inherit the
    binding of the thread that starts them). OSError where a CPU is refused, AttributeError
    where the OS has no binding."""
    os.sched_setaffinity(0, cpus)
    try:
        tasks = os.listdir("/proc/self/task")  # the threads already running (numpy's BLAS)
    except OSError:
        return
    for t in tasks:
        try:
            os.sched_setaffinity(int(t), cpus)
        except (OSError, ValueError):  # a thread that ended meanwhile
            pass


def bind_process(cpus) -> None:
    """Bind this process to ``cpus`` (None: leave it), before it starts its fluid threads,
    and make numba start one thread per CPU unless NUMBA_NUM_THREADS says otherwise. A CPU
    the OS refuses, or an OS without binding, is a usage error naming ``--cpus``."""
    if cpus is None:
        return
    try:
        bind_threads(cpus)
    except (OSError, AttributeError) as exc:  # AttributeError: no binding on this OS
        raise click.BadParameter(
            f"cannot bind to CPUs {list(cpus)}: {exc}", param_hint="--cpus"
        ) from None
    os.environ.setdefault("NUMBA_NUM_THREADS", str(len(cpus)))
