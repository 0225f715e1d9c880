"""The LB worker's kernels run on the pinned numba threading layer (sph_client._numba) and a
process making tens of thousands of short parallel LB steps exits promptly (PEERS.md: with
numba's default TBB layer such a process hung 16-55 s at exit)."""

from __future__ import annotations

import subprocess
import sys
import time

CHILD = """
import numba
from lbm_worker import config
from lbm_worker.lattice import Lattice
from sph_client import _numba
cfg = config.parse({"model": "lbm", "dx": 1e-6, "threads": 2, "gravity": [1.0, 0.0],
                    "domain": {"lo": [0, 0], "hi": [8e-6, 4e-6], "periodic": [True, False]}})
lat = Lattice(cfg, cfg.dt_max)
for _ in range(20000):
    lat.step()
print(numba.threading_layer(), _numba.THREADING_LAYER, lat.threads)
"""


def test_pinned_layer_and_clean_exit_after_many_parallel_steps():
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                       timeout=120)
    wall = time.perf_counter() - t0
    assert r.returncode == 0, r.stderr
    used, pinned, threads = r.stdout.split()
    assert used == pinned and used in ("omp", "workqueue")
    assert wall < 30.0, f"process took {wall:.1f} s (exit hang?)"
