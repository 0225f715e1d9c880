"""The command line of a worker program, and which worker serves which fluid model.

:func:`worker_command` builds the click command of a worker (``sph-worker``, ``lbm-worker``,
``fsic-mock-worker``) from its name, version and handler factory: ``--connect``,
``--outdir``, ``--heartbeat-ms``, ``--timeout-ms``, ``--connect-timeout``, ``--keys`` and
``--insecure`` (:mod:`protocol.security`), ``--cpus`` and ``--io-cpus``
(:mod:`protocol.placement`), ``-v`` and ``--version``; and
``--overlap/--no-overlap`` for a worker whose handler has a fluid-only part to run while the
server integrates (:meth:`~protocol.worker_session.WorkerHandler.prepare_step`).

Fluid models are registered under the entry-point group :data:`FLUID_MODELS_GROUP`: the name
(a case's ``fluid.model``) -> a module with ``SCHEMA`` and ``parse`` (read by the server
before any worker starts) and ``WORKER_MODULE``, the module that serves the model, run as
``python -m WORKER_MODULE`` with the options above when ``mbs-server run`` starts its local
worker (``WORKER_OVERLAP = True`` where that worker takes ``--overlap/--no-overlap``).
:func:`served_by` names that worker, for a worker refusing a model it does not serve.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from importlib.metadata import entry_points

import click

from .cli_options import (
    HEARTBEAT_MS,
    TIMEOUT_MS,
    address_callback,
    link_keys,
    security_options,
)
from .placement import bind_process, placement_options
from .process import run_worker
from .schema import DEFAULT_ENDPOINT, DEFAULT_HEARTBEAT_MS, DEFAULT_TIMEOUT_MS
from .worker_session import WorkerHandler

#: the entry-point group of the fluid models (pyproject.toml)
FLUID_MODELS_GROUP = "fsi_cosim.fluid_models"


def served_by(model: str) -> str | None:
    """The worker program that serves fluid model ``model`` according to its installed
    fluid-model module: its console script (``lbm-worker``) where one runs that module, else
    ``python -m WORKER_MODULE``; None when no installed model of that name names a worker."""
    for ep in entry_points(group=FLUID_MODELS_GROUP):
        if ep.name != model:
            continue
        try:
            module = getattr(ep.load(), "WORKER_MODULE", None)
        except Exception:  # a broken plug-in names no worker
            return None
        if not module:
            return None
        for script in entry_points(group="console_scripts"):
            if script.module == module or script.module.startswith(module + "."):
                return script.name
        return f"python -m {module}"
    return None


def worker_command(
    prog: str,
    version: str,
    handler_factory: Callable[[str | None], WorkerHandler],
    *,
    doc: str,
    overlap: bool = False,
    group: bool = False,
    connect_default: str | None = None,
    outdir_default: str | None = "results",
    before_connect: Callable[[], None] | None = None,
) -> click.Command:
    """The click command of the worker program ``prog``.

    ``handler_factory(outdir)`` makes the session's handler. ``overlap``: add
    ``--overlap/--no-overlap`` (default on). ``group``: a click group, to which the caller
    adds subcommands (the worker options then come before the subcommand's name).
    ``connect_default``: the server to join without ``--connect`` (None: print the help and
    exit 2). ``outdir_default``: the output folder without ``--outdir`` (None: none).
    ``before_connect``: called after the process is bound to its CPUs and before it
    connects (to compile kernels, say, so that SETUP is answered at once).
    """

    @click.pass_context
    def main(
        ctx,
        connect,
        outdir,
        heartbeat_ms,
        timeout_ms,
        connect_timeout,
        keys_dir,
        insecure,
        cpus,
        io_cpus,
        verbose,
        overlap=True,
    ):
        logging.basicConfig(
            level=[logging.WARNING, logging.INFO, logging.DEBUG][min(verbose, 2)],
            format=f"{prog}: %(name)s: %(message)s",
        )
        bind_process(cpus)  # before numba starts its threads: they inherit the binding
        if ctx.invoked_subcommand is not None:
            return
        if connect is None:
            click.echo(ctx.get_help())
            ctx.exit(2)
        keys = link_keys(prog, connect, keys_dir, insecure, bind=False)
        if outdir:
            os.makedirs(outdir, exist_ok=True)
        if before_connect is not None:
            before_connect()
        ctx.exit(
            run_worker(
                handler_factory(outdir),
                connect,
                prog=prog,
                connect_timeout_s=connect_timeout,
                heartbeat_ms=heartbeat_ms,
                timeout_ms=timeout_ms,
                overlap=overlap,
                io_cpus=io_cpus,
                curve=keys,
            )
        )

    main.__doc__ = doc
    port = DEFAULT_ENDPOINT.rsplit(":", 1)[1]
    options = [
        click.version_option(version, prog_name=prog),
        click.option(
            "--connect",
            default=connect_default,
            show_default=connect_default is not None,
            metavar="HOST[:PORT]",
            callback=address_callback(),
            help=f"server to join (host, host:port or tcp://host:port; port default {port})",
        ),
        click.option(
            "--outdir",
            type=click.Path(file_okay=False),
            default=outdir_default,
            show_default=outdir_default is not None,
            help="folder for snapshots and checkpoints",
        ),
        click.option(
            "--heartbeat-ms",
            default=DEFAULT_HEARTBEAT_MS,
            show_default=True,
            type=HEARTBEAT_MS,
            help="proposed heartbeat interval",
        ),
        click.option(
            "--timeout-ms",
            default=DEFAULT_TIMEOUT_MS,
            show_default=True,
            type=TIMEOUT_MS,
            help="proposed peer time-out",
        ),
        click.option(
            "--connect-timeout",
            default=60.0,
            show_default=True,
            type=click.FloatRange(0, min_open=True),
            help="seconds to wait for the server",
        ),
        security_options(bind=False),
    ]
    if overlap:
        options.append(
            click.option(
                "--overlap/--no-overlap",
                default=True,
                show_default=True,
                help="run the fluid-only part while the server integrates (off: when STEP "
                "arrives; faster when worker and server share two cores)",
            )
        )
    options += [
        placement_options,
        click.option("-v", "--verbose", count=True, help="more log output (-vv: debug)"),
    ]
    f = main
    for opt in reversed(options):
        f = opt(f)
    settings = {"help_option_names": ["-h", "--help"]}
    if group:
        return click.group(prog, invoke_without_command=True, context_settings=settings)(f)
    return click.command(prog, context_settings=settings)(f)
