"""The numba threading layer is pinned (fsi_common.numba_setup): OpenMP, else workqueue.

With numba's default TBB layer a process making tens of thousands of short parallel calls
was seen to hang for 16-55 s at exit (docs/peers.md); this runs such a process.
"""

from __future__ import annotations

import pytest
from support import last_words_then_exit

pytestmark = [pytest.mark.e2e]

CHILD = """
import numpy as np, numba
from fsi_common import numba_setup
from sph_client.fluid import pressures
rho = np.full(64, 1000.0); p = np.empty(64)
for _ in range(20000):
    pressures(rho, 1000.0, 1.0, p)
print(numba.threading_layer(), numba_setup.THREADING_LAYER, flush=True)
"""


@pytest.mark.slow
def test_pinned_layer_and_clean_exit_after_many_parallel_calls():
    used, pinned = last_words_then_exit(CHILD, work_timeout=120).split()
    assert used == pinned and used in ("omp", "workqueue")
