"""The SPH worker on MPI ranks: rank 0 speaks the protocol, the others follow its calls.

``mpiexec -n N sph-worker --connect HOST`` starts N copies of the worker. Rank 0 connects to
the server as a single peer (the protocol does not change); ranks 1..N-1 never open a
socket: they wait in :func:`follow` for rank 0's broadcast of each handler call (SETUP,
the fluid-only part, STEP, SNAPSHOT, CHECKPOINT, close) with its message, and make the same
call. Every rank builds the same model from SETUP and keeps its slab of it
(:func:`~sph_client.parallel.integrator.distribute`); the nodal forces and their
linearisation come out the same on every rank (summed in rank order), and rank 0 sends them.

Failures: an error of the physics or of the case (a :class:`~protocol.errors.CosimError`)
happens on every rank alike, since the ranks agree on the state of each step (blow-up
checks see the maximum over all ranks); rank 0 reports it, the followers wait for the next
call. Anything else on a follower aborts the whole MPI job (``MPI_Abort``), and so does rank
0's exit in the middle of a call: a dying rank ends the job, and the server, which sees rank
0 only, notices the lost peer by its heartbeats.
"""

from __future__ import annotations

import atexit
import logging
import os

from protocol.codec import Msg
from protocol.errors import CosimError, SetupError
from protocol.schema import ErrorCode

from .. import config
from ..worker import SPHWorker
from .integrator import distribute, unsupported

log = logging.getLogger("sph_client.parallel")


class RankWorker(SPHWorker):
    """:class:`~sph_client.worker.SPHWorker` on one rank of ``comm``."""

    def __init__(self, outdir: str | None, comm):
        super().__init__(outdir if comm.rank == 0 else None)
        self.comm = comm
        #: rank 0 is inside a call its followers make too (an exit now must abort them)
        self.busy = False

    def _lead(self, what: str, msg: Msg | None = None) -> None:
        if self.comm.rank == 0:
            self.comm.bcast((what, msg), root=0)
            self.busy = True

    def _done(self):
        self.busy = False

    def setup(self, msg: Msg) -> dict:
        self._lead("setup", msg)
        try:
            why = unsupported(config.parse(msg["fluid"]))
        except CosimError:
            why = None  # the serial setup below names the fault
        if why is not None:
            self._done()
            raise SetupError(
                f"SETUP fluid on {self.comm.size} MPI ranks: {why}", ErrorCode.UNSUPPORTED
            )
        if msg["fluid"].get("threads") is None:
            _share_cores(self.comm)
        try:
            out = super().setup(msg)
            try:
                distribute(self.model, self.comm)
            except ValueError as exc:
                raise SetupError(f"SETUP fluid on {self.comm.size} MPI ranks: {exc}") from None
        finally:
            self._done()
        it = self.model.integrator
        if self.comm.rank == 0:
            log.info(
                "sph: %d particles on %d MPI ranks, slab cuts %s m",
                it.n,
                self.comm.size,
                ", ".join(f"{c:.4g}" for c in it.slabs.cuts),
            )
        out["info"]["mpi_ranks"] = self.comm.size
        return out

    def prepare_step(self) -> None:
        self._lead("prepare_step")
        try:
            super().prepare_step()
        finally:
            self._done()

    def step(self, msg: Msg) -> dict:
        self._lead("step", msg)
        try:
            out = super().step(msg)
        finally:
            self._done()
        it = self.model.integrator
        out["fields"]["mpi_comm_s"] = it.t_comm
        return out

    def save_step_start(self, msg: Msg) -> None:
        # implicit coupling (FSIC 1.2 'rollback'): the step-start state lives on every rank;
        # its save and restore across ranks are not written yet
        raise CosimError(
            "implicit coupling (solver.coupling: implicit) is not supported on MPI ranks yet; "
            "use the weak coupling or one process",
            ErrorCode.UNSUPPORTED,
        )

    restore_step_start = save_step_start

    def snapshot(self, msg: Msg):
        self._lead("snapshot", msg)
        try:
            return super().snapshot(msg)
        finally:
            self._done()

    def checkpoint(self, msg: Msg):
        self._lead("checkpoint", msg)
        try:
            if self.comm.rank == 0:
                return super().checkpoint(msg)
            self.model.integrator.completed_state()  # its collective part
            return "", 0
        finally:
            self._done()

    def close(self) -> None:
        self._lead("close")
        self._done()
        super().close()


def _share_cores(comm) -> None:
    """Numba threads of this rank: the host's cores shared by its ranks (NUMBA_NUM_THREADS
    in the environment wins)."""
    import numba
    from mpi4py import MPI

    if "NUMBA_NUM_THREADS" in os.environ:
        return
    local = comm.Split_type(MPI.COMM_TYPE_SHARED).size
    n = max(1, (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1) // local)
    numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))


def follow(comm) -> int:
    """A follower rank's loop: make rank 0's calls until it exits; returns the exit status."""
    w = RankWorker(None, comm)
    while True:
        what, msg = comm.bcast(None, root=0)
        if what == "exit":
            return 0
        try:
            fn = getattr(w, what)
            fn() if msg is None else fn(msg)
        except CosimError as exc:  # rank 0 meets the same and reports it
            log.info("rank %d: %s", comm.rank, exc)
        except BaseException:
            log.exception("rank %d failed in %s; aborting the MPI job", comm.rank, what)
            comm.Abort(1)


def lead(comm) -> None:
    """Make rank 0 lead: the ``sph`` model served by :class:`RankWorker`, and at exit its
    followers released (or, when rank 0 leaves inside a call, the job aborted)."""
    from .. import cli

    workers: list[RankWorker] = []

    def factory(outdir):
        w = RankWorker(outdir, comm)
        workers.append(w)
        return w

    cli.FLUID_MODELS["sph"] = factory

    def release():
        if any(w.busy for w in workers):
            comm.Abort(1)
        comm.bcast(("exit", None), root=0)

    atexit.register(release)
