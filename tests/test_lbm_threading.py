"""The LB worker's kernels run on the pinned numba threading layer (fsi_common.numba_setup)
and a process making ten thousand short parallel LB steps exits promptly (docs/peers.md: with
numba's default TBB layer such a process hung 16-55 s at exit). Each parallel call waits for
both cores: on a loaded 2-core machine this child takes a minute or more (4 ms a call), on a
quiet one expected about a second; the check is on the exit alone (tests/support.py)."""

from __future__ import annotations

import pytest
from support import last_words_then_exit

pytestmark = [pytest.mark.e2e]

CHILD = """
import numba
from lbm_worker import config
from lbm_worker.lattice import Lattice
from fsi_common import numba_setup
cfg = config.parse({"model": "lbm", "dx": 1e-6, "threads": 2, "gravity": [1.0, 0.0],
                    "domain": {"lo": [0, 0], "hi": [8e-6, 4e-6], "periodic": [True, False]}})
lat = Lattice(cfg, cfg.dt_max)
for _ in range(10000):
    lat.step()
print(numba.threading_layer(), numba_setup.THREADING_LAYER, lat.threads, flush=True)
"""


def test_pinned_layer_and_clean_exit_after_many_parallel_steps():
    used, pinned, threads = last_words_then_exit(CHILD, work_timeout=300).split()
    assert used == pinned and used in ("omp", "workqueue") and threads == "2"
