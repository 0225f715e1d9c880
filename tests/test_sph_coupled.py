"""The two real processes together: mbs-server with the SPH worker on the README's demo case
(Table 1 case 2 at 25 particles per width), against the converged reference of PHYSICS.md.

Bounds for this coarse resolution, from the run recorded in docs/mbs.md: drag and lift within
10 % and 15 % of the converged values (seen: -3.7 % and +3.3 %), the torque of the right sign
(40 % high here: resolution, issue 5). A broken force field, coupling or sign convention
fails them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
FX, FY, M = 2.1053e-3, 4.6014e-4, -1.4831e-9  # N/m, N/m, N m/m (PHYSICS.md section 2)


def test_demo_cell_channel_coupled_with_sph(tmp_path):
    out = tmp_path / "demo.h5"
    r = subprocess.run([sys.executable, "-m", "mbs_server", "run",
                        str(ROOT / "cases" / "demo_cell_channel.yaml"), "-o", str(out), "-q"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"] and f.attrs["worker"].startswith("fsi-cosim sph-worker")
        assert f.attrs["coupling"] == "linearized"
        assert 2500 < f.attrs["n_particles"] < 3500
        t = f["time"][:]
        F = f["bodies/cell/fsi_force"][:]
        T = f["bodies/cell/fsi_torque"][:]
        q = f["bodies/cell/q"][:]
        files = [s.decode() for s in f["fluid/snapshot_file"][:]]
    assert t[-1] == np.float64(1.5e-3) or abs(t[-1] - 1.5e-3) < 1e-9
    np.testing.assert_allclose(q[-1], [75e-6, 12.5e-6, 0.0], atol=1e-15)  # held in place
    late = t > 1.2e-3
    fx, fy, m = F[late, 0].mean(), F[late, 1].mean(), T[late].mean()
    assert abs(fx / FX - 1) < 0.10, fx
    assert abs(fy / FY - 1) < 0.15, fy
    assert m < 0 and abs(m / M - 1) < 0.6, m
    assert len(files) == 6 and all(Path(p.split(";")[0]).exists() for p in files)
