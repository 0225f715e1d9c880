"""``sph-worker``: the SPH fluid worker process.

``sph-worker --connect HOST[:PORT]`` joins a server and serves one session. The fluid model
is chosen by the server's SETUP (``fluid.model``) from :data:`FLUID_MODELS`: the SPH solver
(``sph``) or the analytic ``mock-drag`` fluid (for tests). Another model is refused with
UNSUPPORTED naming the worker that serves it (``lbm``: ``lbm-worker``).
``sph-worker run CASE`` runs a fluid-only case without a server.

Placement: ``--cpus`` binds the process (and its fluid threads) to a CPU list, ``--io-cpus``
puts ZeroMQ's I/O thread on others (for instance the server's core), so that receiving STEP
and sending FORCES do not preempt the fluid (docs/benchmarks.md, "Coupling overhead").
"""

from __future__ import annotations

import click

from protocol.codec import Msg
from protocol.errors import SetupError
from protocol.mock_worker import MOCK_MODEL, MockDragWorker
from protocol.schema import ErrorCode
from protocol.worker_cli import served_by, worker_command
from protocol.worker_session import WorkerHandler

from . import __version__

#: fluid model name (SETUP ``fluid.model``) -> handler class (or "module:Class", imported
#: when first used: the SPH solver's numba import is paid only by runs that use it), called
#: with the output folder
FLUID_MODELS = {MOCK_MODEL: MockDragWorker, "sph": "sph_client.worker:SPHWorker"}


def fluid_model(name: str):
    cls = FLUID_MODELS[name]
    if isinstance(cls, str):
        import importlib

        mod, _, attr = cls.partition(":")
        cls = FLUID_MODELS[name] = getattr(importlib.import_module(mod), attr)
    return cls


class DispatchingWorker(WorkerHandler):
    """Picks the fluid handler named by SETUP and forwards every call to it."""

    name = "fsi-cosim sph-worker"
    impl_version = __version__
    # HELLO comes before SETUP names the model: offer what any model may do; a model
    # lacking a requested feature refuses it in SETUP (BAD_SETUP / UNSUPPORTED)
    capabilities = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")

    def __init__(self, outdir: str | None):
        self.outdir = outdir
        self.impl: WorkerHandler | None = None

    def setup(self, msg: Msg) -> dict:
        model = msg["fluid"].get("model")
        if model not in FLUID_MODELS:
            other = served_by(str(model))
            elsewhere = f"; model {model!r} is served by {other}" if other else ""
            raise SetupError(
                f"SETUP fluid 'model' is {model!r}; sph-worker serves "
                f"{', '.join(sorted(FLUID_MODELS))}{elsewhere}",
                ErrorCode.UNSUPPORTED,
            )
        self.impl = fluid_model(model)(self.outdir)
        if msg["substeps"] > 1 and "subcycling" not in self.impl.capabilities:
            raise SetupError(
                f"fluid model {model!r} does not sub-cycle (SETUP 'substeps' is {msg['substeps']})",
                ErrorCode.UNSUPPORTED,
            )
        return self.impl.setup(msg)

    def prepare_step(self) -> None:
        if self.impl is not None:
            self.impl.prepare_step()

    def step(self, msg: Msg) -> dict:
        return self.impl.step(msg)

    def save_step_start(self, msg: Msg) -> None:
        self.impl.save_step_start(msg)

    def restore_step_start(self, msg: Msg) -> None:
        self.impl.restore_step_start(msg)

    def snapshot(self, msg: Msg):
        return self.impl.snapshot(msg)

    def checkpoint(self, msg: Msg):
        return self.impl.checkpoint(msg)

    def close(self) -> None:
        if self.impl is not None:
            self.impl.close()


def _mpi_ranks() -> None:
    """Under ``mpiexec -n N`` (N > 1): rank 0 leads and connects, the others follow it and
    never connect (:mod:`sph_client.parallel.worker`)."""
    from .parallel import MPIUnavailable, launched_ranks, world

    if launched_ranks() < 2:
        return
    try:
        comm = world()
    except MPIUnavailable as exc:
        raise click.ClickException(str(exc)) from None
    from .parallel.worker import follow, lead

    if comm.rank > 0:
        raise SystemExit(follow(comm))
    lead(comm)


main = worker_command(
    "sph-worker",
    __version__,
    DispatchingWorker,
    overlap=True,
    group=True,
    before_connect=_mpi_ranks,
    doc="""SPH fluid worker of fsi-cosim.

    Join a server with --connect; the server's SETUP chooses the fluid model.
    """,
)


@main.command("run")
@click.argument("case", type=click.Path(exists=True, dir_okay=False))
@click.option(
    "-o",
    "--outdir",
    type=click.Path(file_okay=False),
    default=None,
    help="output folder (default: results/<case name>)",
)
@click.option("--steps", type=click.IntRange(1), default=None, help="override run.steps")
@click.option("--threads", type=click.IntRange(1), default=None, help="numba threads")
def run_cmd(case, outdir, steps, threads):
    """Run a fluid-only SPH case (the fluid map plus a 'run' section) standalone."""
    import os

    from protocol.errors import CosimError

    from .standalone import load_case, run_case

    try:
        cfg, run = load_case(case)
    except CosimError as exc:
        raise click.ClickException(exc.message) from None
    if steps is not None:
        run["steps"] = steps
    if threads is not None:
        cfg.threads = threads
    if outdir is None:
        outdir = os.path.join("results", os.path.splitext(os.path.basename(case))[0])
    from .parallel import MPIUnavailable, launched_ranks, world

    if launched_ranks() > 1:  # mpiexec -n N sph-worker run CASE (docs/mpi.md)
        from .parallel.standalone import run_case_ranks

        try:
            comm = world()
        except MPIUnavailable as exc:
            raise click.ClickException(str(exc)) from None
        try:
            run_case_ranks(cfg, run, outdir, comm, echo=lambda s: click.echo(s, err=True))
        except ValueError as exc:
            raise click.ClickException(str(exc)) from None
        return
    run_case(cfg, run, outdir, echo=lambda s: click.echo(s, err=True))
