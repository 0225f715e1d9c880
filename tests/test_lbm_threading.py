"""The LB worker's kernels run on the pinned numba threading layer (fsi_common.numba_setup)
and a process making ten thousand short parallel LB steps exits promptly (docs/peers.md: with
numba's default TBB layer such a process hung 16-55 s at exit). Each parallel call waits for
both cores: on a loaded 2-core machine this child takes a minute or more (4 ms a call), on a
quiet one expected about a second; the assertion is on the exit alone."""

from __future__ import annotations

import subprocess
import sys
import time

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
import time
print(numba.threading_layer(), numba_setup.THREADING_LAYER, lat.threads, time.time(), flush=True)
"""


def test_pinned_layer_and_clean_exit_after_many_parallel_steps():
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True,
                       timeout=300)
    exited = time.time()
    assert r.returncode == 0, r.stderr
    used, pinned, threads, done = r.stdout.split()
    assert used == pinned and used in ("omp", "workqueue") and threads == "2"
    # from the end of the loop to the end of the process: the exit itself
    assert exited - float(done) < 10.0, f"exit took {exited - float(done):.1f} s (hang?)"
