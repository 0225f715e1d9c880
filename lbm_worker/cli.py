"""``lbm-worker``: the lattice Boltzmann fluid worker process.

``lbm-worker --connect HOST[:PORT]`` joins a server and serves one session with the ``lbm``
fluid model (SETUP ``fluid.model: lbm``); ``mbs-server run`` starts it as its local worker for
a case with that model. The LB step has no fluid-only part to overlap with the server's
step (every LB step needs the new surface state), so this worker has no ``--overlap``.
"""

from __future__ import annotations

from protocol.codec import Msg
from protocol.errors import SetupError
from protocol.schema import ErrorCode
from protocol.worker_cli import worker_command
from protocol.worker_session import WorkerHandler

from . import __version__
from .config import MODEL


class LBMOnlyWorker(WorkerHandler):
    """Serves the ``lbm`` model only; refuses any other ``fluid.model`` with UNSUPPORTED.
    The LB solver (numba) is imported when SETUP asks for it."""

    name = "fsi-cosim lbm-worker"
    impl_version = __version__
    capabilities = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")

    def __init__(self, outdir: str | None):
        self.outdir = outdir
        self.impl: WorkerHandler | None = None

    def setup(self, msg: Msg) -> dict:
        model = msg["fluid"].get("model") if isinstance(msg["fluid"], dict) else None
        if model != MODEL:
            raise SetupError(
                f"SETUP fluid 'model' is {model!r}; lbm-worker serves only "
                f"'{MODEL}' (sph-worker serves the others)",
                ErrorCode.UNSUPPORTED,
                field="fluid",
            )
        from .worker import LBMWorker

        self.impl = LBMWorker(self.outdir)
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


def _warm_up() -> None:
    """The numba kernels loaded before HELLO: SETUP then answers at once."""
    from .worker import warm_up

    warm_up()


main = worker_command(
    "lbm-worker",
    __version__,
    LBMOnlyWorker,
    before_connect=_warm_up,
    doc="""Lattice Boltzmann fluid worker of fsi-cosim (fluid model 'lbm').

    Join a server with --connect.
    """,
)
