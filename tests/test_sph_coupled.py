"""The two real processes together: mbs-server with the SPH worker on the README's demo case
(Table 1 case 2 at 25 particles per width, the default 'accurate' scheme), against the
converged reference of docs/validation.md.

Bounds for this coarse resolution (the cell is 4 dx across), as README and the demo case state
them: drag, lift and torque within 10, 20 and 15 % of the converged values (measured -8.2,
-16.3 and -11.4 %, the means over the run's second half, as the run's closing table gives
them), and no particle-free hole of 2 dx or more near the cell at any snapshot (the paper's
force fields left a void of 5-6 dx behind it). A broken boundary model, coupling or sign
convention fails them.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbs_server.plot import _outlines, plot_results
from mbs_server.reference import comparison, max_hole

pytestmark = [pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
FX, FY, M = 2.1053e-3, 4.6014e-4, -1.4831e-9  # N/m, N/m, N m/m (docs/validation.md)


@pytest.mark.slow
def test_demo_cell_channel_coupled_with_sph(tmp_path, monkeypatch):
    out = tmp_path / "demo.h5"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mbs_server",
            "run",
            str(ROOT / "cases" / "demo_cell_channel.yaml"),
            "-o",
            str(out),
            "-q",
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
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
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(T))
    rows = {r["quantity"]: r for r in comparison(out)}  # the case's reference section
    assert (rows["fx"]["reference"], rows["fy"]["reference"], rows["torque"]["reference"]) == (
        FX,
        FY,
        M,
    )
    assert abs(rows["fx"]["error"]) < 0.10, rows["fx"]
    assert abs(rows["fy"]["error"]) < 0.20, rows["fy"]
    assert abs(rows["torque"]["error"]) < 0.15, rows["torque"]
    # every 0.25 ms from 0 to the end, 1.5 ms, included
    assert len(files) == 7 and all(Path(p.split(";")[0]).exists() for p in files)
    # no void near the cell: the largest particle-free hole within 6 dx of its surface
    dx = 2e-6
    with h5py.File(files[-1].split(";")[0], "r") as f:
        for k in sorted(f["snapshots"])[1:]:
            x = f["snapshots"][k]["x"][:]
            hole = max_hole(x, (75e-6, 12.5e-6), 4e-6, dx, 6 * dx, (0.0, 0.0), (250e-6, 50e-6))
            assert hole < 2 * dx, (k, hole / dx)
    # the figures: the snapshot with the cell's outline, the reference table beside them
    written = plot_results(out)
    assert {p.name for p in written} >= {"demo_snapshot.png", "demo_reference.txt"}
    assert "drag fx" in (tmp_path / "demo_reference.txt").read_text()
    nodes, seg = _outlines(out, None)[0]
    np.testing.assert_allclose(
        np.hypot(nodes[:, 0] - 75e-6, nodes[:, 1] - 12.5e-6), 4e-6, rtol=1e-12
    )
    assert seg.shape == (64, 2)
    # a fluid file ahead of the records (a run still going, or one cut by a fault): the still
    # shows the last snapshot the results file lists, which its bodies' records match
    import mbs_server.plot as plot

    fluid = Path(files[-1].split(";")[0])
    with h5py.File(fluid, "a") as f:
        f.copy(f["snapshots"][sorted(f["snapshots"])[-1]], "snapshots/99999")
        f["snapshots/99999"].attrs["t"] = 1.0
    read, real = [], plot.read_frame
    monkeypatch.setattr(plot, "read_frame", lambda p, i: read.append(i) or real(p, i))
    plot_results(out)
    plot_results(out, at=0.6e-3)  # mbs-server plot --at: the snapshot nearest to it
    with h5py.File(out, "r") as f:
        index, times = f["fluid/snapshot_index"][:], f["fluid/snapshot_time"][:]
    assert read == [int(index[-1]), int(index[np.argmin(abs(times - 0.6e-3))])]
    assert 99999 not in read and abs(times[index == read[1]][0] - 0.5e-3) < 1e-9
