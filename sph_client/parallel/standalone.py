"""A fluid-only case on MPI ranks: ``mpiexec -n N sph-worker run case.yaml`` (docs/mpi.md).

The run of :func:`sph_client.standalone.run_case`, each rank stepping its slab; snapshots
and ``run.json`` are written by rank 0. The summary adds the ranks' share of the step spent
in migration and halo exchange (``comm_s``) and each rank's resident memory.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from ..free_surface import FreeSurfaceTerms
from ..model import FluidModel
from ..snapshot import SnapshotWriter
from ..standalone import snapshotter
from .integrator import distribute, unsupported


def rss_bytes() -> int:
    """This process's resident memory now (bytes; 0 where /proc is absent)."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def run_case_ranks(cfg, run: dict, outdir: str | None, comm, echo=print, imbalance=None):
    """Run a fluid-only case on the ranks of ``comm``; the summary (rank 0's, also written
    to ``outdir/run.json``; None on the other ranks)."""
    why = unsupported(cfg)
    if why is not None:
        raise ValueError(f"on {comm.size} MPI ranks: {why}")
    rank0 = comm.rank == 0
    if cfg.threads is None:
        from .worker import _share_cores

        _share_cores(comm)
    t0 = time.perf_counter()
    model = FluidModel(cfg)
    terms = FreeSurfaceTerms(model)
    it = distribute(model, comm, imbalance)
    t_build = time.perf_counter() - t0
    steps = (
        run["steps"] if run["steps"] is not None else math.ceil(run["t_end"] / it.dt * (1 - 1e-12))
    )
    writer = SnapshotWriter(outdir) if outdir and rank0 else None
    every = run["snapshot_every"]
    counts = []

    snap = snapshotter(cfg, it, writer, counts)

    snap()
    if rank0:
        echo(
            f"sph: {it.n} particles on {comm.size} ranks, dt {it.dt:.4g} s, {steps} steps, "
            f"{model.threads} threads per rank"
        )
    step_s = np.zeros(steps)
    comm_s = np.zeros(steps)
    comm.Barrier()
    for s in range(1, steps + 1):
        t1 = time.perf_counter()
        terms.step()
        step_s[s - 1] = time.perf_counter() - t1
        comm_s[s - 1] = it.t_comm
        if every and s % every == 0 and s != steps:
            snap()
        if rank0 and run["log_every"] and s % run["log_every"] == 0:
            echo(f"  step {s}  t {it.t:.6g} s  |v|max {math.sqrt(it.v2max):.4g} m/s")
    comm.Barrier()
    t_loop = float(step_s.sum())
    snap()
    mine = {
        "owned": it.n_own,
        "ghosts": it.n_halo,
        "rss_bytes": rss_bytes(),
        "step_median_s": float(np.median(step_s)) if steps else 0.0,
        "comm_median_s": float(np.median(comm_s)) if steps else 0.0,
        "loop_s": t_loop,
    }
    ranks = comm.gather(mine, root=0)
    if not rank0:
        return None
    loop = max(r["loop_s"] for r in ranks)
    summary = {
        "info": dict(model.info(), mpi_ranks=comm.size),
        "steps": steps,
        "t": it.t,
        "build_s": t_build,
        "loop_s": loop,
        "step_median_s": max(r["step_median_s"] for r in ranks),
        "particle_steps_per_s": it.n * steps / loop if loop > 0 else None,
        "v_max": float(np.sqrt(it.v2max)),
        "particle_counts": counts,
        "recuts": it.recuts,
        "ranks": ranks,
    }
    if outdir:
        os.makedirs(outdir, exist_ok=True)
        with open(os.path.join(outdir, "run.json"), "w") as fh:
            json.dump(summary, fh, indent=1)
    echo(
        f"sph: done, t = {it.t:.6g} s, {summary['particle_steps_per_s']:.3g} particle-steps/s "
        f"on {comm.size} ranks"
    )
    return summary
