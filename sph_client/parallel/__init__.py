"""The SPH worker on MPI: slabs of the fluid along x on the ranks of ``mpiexec`` (docs/mpi.md).

:func:`world` is the one door to MPI: it imports mpi4py only when the process was started by
an MPI launcher (or when asked to), and turns a missing mpi4py into one clear error.
"""

from __future__ import annotations

import os

#: environment variables an MPI launcher sets to the number of ranks (MPICH/hydra and PMI,
#: Open MPI, PMIx, Slurm)
_SIZE_VARS = ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "MPI_LOCALNRANKS", "SLURM_NTASKS")


class MPIUnavailable(RuntimeError):
    """MPI was asked for (the process runs under mpiexec) but mpi4py is not installed."""


def launched_ranks() -> int:
    """The number of ranks the launcher started, from its environment (1 without one); reads
    no MPI library."""
    for k in _SIZE_VARS[:3]:
        v = os.environ.get(k)
        if v and v.isdigit():
            return int(v)
    return 1


def world():
    """``MPI.COMM_WORLD`` (mpi4py), or :class:`MPIUnavailable` naming the fix."""
    try:
        from mpi4py import MPI
    except ImportError:
        raise MPIUnavailable(
            f"sph-worker runs under an MPI launcher ({launched_ranks()} ranks) but mpi4py is "
            "not installed: pip install '.[mpi]' (mpi4py and the mpich wheel), or run it "
            "without mpiexec"
        ) from None
    return MPI.COMM_WORLD
