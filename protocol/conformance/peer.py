"""A model-agnostic worker for conformance tests of servers.

``python -m protocol.conformance.peer --connect ENDPOINT [--delay-s S]`` accepts whatever
SETUP describes, answers every STEP with
:func:`~protocol.conformance.harness.reference_forces` (the mock drag law for the mock fluid,
zero otherwise) after ``--delay-s`` seconds, and prints ``step N`` on stdout after each reply,
so that a test can kill it at a known point of the run.
"""

from __future__ import annotations

import sys
import time

import click
import numpy as np

from ..codec import Msg
from ..process import run_worker
from ..worker_session import WorkerHandler
from .harness import reference_forces


class ZeroForceWorker(WorkerHandler):
    name = "fsi-cosim conformance peer"
    impl_version = "1.0"
    capabilities = ("linearization", "snapshot", "checkpoint")

    def __init__(self, delay_s: float = 0.0):
        self.delay_s = delay_s
        self.pending_print: int | None = None

    def setup(self, msg: Msg) -> dict:
        self.fluid, self.segments = dict(msg["fluid"]), np.array(msg["segments"])
        dt = msg["dt"] if msg["dt"] > 0 else 1e-4
        return {"dt": dt, "dt_stable": dt, "n_particles": 0}

    def prepare_step(self) -> None:
        if self.pending_print is not None:  # FORCES has gone out
            print(f"step {self.pending_print}", flush=True)
            self.pending_print = None

    def step(self, msg: Msg) -> dict:
        if self.delay_s:
            time.sleep(self.delay_s)
        n = len(msg["x"])
        f, diag = reference_forces(self.fluid, msg["x"], msg["v"], self.segments)
        out = {"f": f}
        if msg.get("linearization"):
            idx = np.arange(n, dtype=np.int32)
            out.update(dfdv_rows=idx, dfdv_cols=idx, dfdv=diag[:, None, None] * np.eye(2))
        self.pending_print = msg["step"]
        return out

    def snapshot(self, msg: Msg):
        return [], {}

    def checkpoint(self, msg: Msg):
        return "none", 0


@click.command()
@click.option("--connect", required=True)
@click.option("--delay-s", default=0.0, type=float)
def main(connect: str, delay_s: float) -> None:
    sys.exit(run_worker(ZeroForceWorker(delay_s), connect, prog="conformance-peer"))


if __name__ == "__main__":
    main()
