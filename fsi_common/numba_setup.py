"""numba settings shared by every compiled kernel of the workers (SPH and lattice Boltzmann).

The threading layer is pinned here, before the first parallel kernel runs: with numba's
default TBB layer a process that makes tens of thousands of short parallel calls was seen to
hang for 16-55 s at exit (docs/peers.md); the OpenMP layer does not. Where numba has
no OpenMP layer the portable ``workqueue`` layer is used. An explicit ``NUMBA_THREADING_LAYER``
of ``omp`` or ``workqueue`` in the environment is respected.

``FASTMATH`` is the set of LLVM fast-math flags used by the hot loops: re-association and
contraction (so that reductions vectorise and multiply-adds fuse), reciprocal approximations
and no signed zeros. It deliberately leaves out ``nnan`` and ``ninf``, so that a blow-up still
shows as NaN and is caught by the finiteness checks.
"""

from __future__ import annotations

import os

import numba

FASTMATH = {"reassoc", "contract", "arcp", "nsz"}


def _pick_layer() -> str:
    env = os.environ.get("NUMBA_THREADING_LAYER", "").lower()
    if env in ("omp", "workqueue"):
        return env
    try:
        from numba.np.ufunc import omppool  # noqa: F401  (probe: is the OpenMP layer built?)
    except ImportError:
        return "workqueue"
    return "omp"


THREADING_LAYER = _pick_layer()
numba.config.THREADING_LAYER = THREADING_LAYER


def set_threads(n: int | None) -> int:
    """Use ``n`` threads in the parallel kernels (None: all); return the number in use."""
    if n is not None:
        numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
    return numba.get_num_threads()
