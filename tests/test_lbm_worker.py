"""The LB worker's forces, linearisation, sub-cycling, checkpoints and the server path."""

import copy
import os
import subprocess
import sys

import numpy as np
import pytest

from fsi_common.messages import circle, setup_message, step_message
from lbm_worker.validation import channel_fluid
from lbm_worker.worker import LBMWorker
from protocol.errors import SetupError

CENTRE = (75e-6, 20e-6)


def _worker(cells=25, substeps=1, dt=0.0, omega=30000.0, vel=(0.05, 0.01), **extra):
    w = LBMWorker(None)
    x, v = circle(CENTRE, 4e-6, omega, 0.0, vel=vel)
    ready = w.setup(setup_message(channel_fluid(cells, **extra), x, v, dt=dt, substeps=substeps))
    return w, ready


def _advance(w, dt, steps, omega=30000.0, vel=(0.05, 0.01), t0=0.0, k0=0):
    out = None
    for k in range(1, steps + 1):
        t = t0 + k * dt
        x, v = circle(np.add(CENTRE, np.multiply(vel, t)), 4e-6, omega, t, vel=vel)
        out = w.step(step_message(k0 + k, t, dt, x, v, linearization=True))
    return out, x, v


def test_nodal_resultant_is_eq14_about_any_point():
    """The nodal forces' resultant, and their torque about the centre and about an arbitrary
    point, equal the sums of eq. 14 over the covered cells to round-off (one LB step per
    coupling step, so that FORCES is the last LB step's force)."""
    w, ready = _worker(even_substeps=False)
    out, x, _ = _advance(w, ready["dt"], 40)
    f = out["f"]
    lat = w.lat
    F = lat.cell_forces()
    xc = np.stack([(lat.ci + 0.5) * lat.dx, (lat.cj + 0.5) * lat.dx], 1)
    scale = np.abs(F).sum()
    assert np.allclose(f.sum(0), F.sum(0), rtol=0, atol=1e-13 * scale)
    for p in (np.mean(x, 0), np.array([-3e-4, 7e-5])):
        t_nodes = np.sum((x - p)[:, 0] * f[:, 1] - (x - p)[:, 1] * f[:, 0])
        t_cells = np.sum((xc - p)[:, 0] * F[:, 1] - (xc - p)[:, 1] * F[:, 0])
        assert t_nodes == pytest.approx(t_cells, rel=1e-11, abs=1e-13 * scale * 1e-4)


def test_linearisation_equals_finite_differences():
    """dfdv against central differences of the worker's FORCES with respect to each node
    velocity of STEP, from the same fluid state; a moving, turning cell. Negative
    semi-definite: the fluid's added damping. One LB step per coupling step: the populations
    of the step are then those the step starts from."""
    w, ready = _worker(even_substeps=False)
    dt = ready["dt"]
    _advance(w, dt, 20)
    t = 21 * dt
    vel = (0.05, 0.01)
    x, v = circle(np.add(CENTRE, np.multiply(vel, t)), 4e-6, 30000.0, t, vel=vel)
    base = copy.deepcopy(w)
    out = copy.deepcopy(base).step(step_message(21, t, dt, x, v, linearization=True))
    n = len(x)
    D = np.zeros((2 * n, 2 * n))
    for r, c, blk in zip(out["dfdv_rows"], out["dfdv_cols"], out["dfdv"], strict=True):
        D[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += blk
    h = 1e-3  # m/s; the force is affine in the velocities within a step
    for j in (0, 17, 40):
        for b in range(2):
            vp, vm = v.copy(), v.copy()
            vp[j, b] += h
            vm[j, b] -= h
            fp = copy.deepcopy(base).step(step_message(21, t, dt, x, vp))["f"]
            fm = copy.deepcopy(base).step(step_message(21, t, dt, x, vm))["f"]
            fd = ((fp - fm) / (2 * h)).ravel()
            assert np.allclose(D[:, 2 * j + b], fd, rtol=1e-6, atol=1e-7 * np.abs(D).max()), (j, b)
    assert np.all(np.linalg.eigvalsh(0.5 * (D + D.T)) <= 1e-12 * np.abs(D).max())


def test_linearisation_with_subcycling_follows_the_spec():
    """With k sub-steps dfdv is (1/k) sum_j (j/k) d f_j / d v_j (SPEC 6.5), each sub-step's
    derivative with the populations it started from: for a resting cell (geometry fixed),
    (k + 1) / (2 k) times the single-step blocks."""

    def blocks(k):
        w, r = _worker(substeps=k, omega=0.0, vel=(0.0, 0.0), even_substeps=False)
        x, v = circle(CENTRE, 4e-6, 0.0, 0.0)
        out = w.step(step_message(1, r["dt"], r["dt"], x, v, linearization=True))
        return out["dfdv"]

    assert np.allclose(blocks(3), (4 / 6) * blocks(1), rtol=1e-12, atol=0)


def test_subcycling_splits_the_server_step():
    """A server step of 7.5 LB steps is split into 8 equal LB steps (tau lowered); 6.5 into 7
    without even_substeps; with dt = 0 the worker chooses 2 LB steps per coupling step (1
    without even_substeps, 6 for substeps = 3)."""
    w1, r1 = _worker(even_substeps=False)
    lb = r1["dt"]
    assert r1["dt"] == pytest.approx(w1.lat.cfg.dt_max) and r1["info"]["substeps"] == 1
    w, r = _worker(dt=7.5 * lb)
    assert r["info"]["substeps"] == 8 and r["dt"] == pytest.approx(7.5 * lb)
    assert w.lat.tau == pytest.approx(0.5 + 0.5 * 7.5 / 8)
    w, r = _worker(dt=6.5 * lb, even_substeps=False)
    assert r["info"]["substeps"] == 7
    w2, r2 = _worker()
    assert r2["dt"] == pytest.approx(2 * lb) and w2.lat.tau == 1.0
    w3, r3 = _worker(substeps=3)
    assert r3["dt"] == pytest.approx(6 * lb) and r3["info"]["substeps"] == 6


def test_checkpoint_restart_is_exact(tmp_path):
    w, ready = _worker()
    dt = ready["dt"]
    w.outdir = str(tmp_path)
    _advance(w, dt, 10)
    ref, size = w.checkpoint(
        step_message(0, 0, 0, [[0, 0]], [[0, 0]]).__class__(
            "CHECKPOINT", 1, (1, 0), fields={"index": 0, "step": 10, "t": 10 * dt}
        )
    )
    assert os.path.getsize(ref) == size
    a, _, _ = _advance(w, dt, 5, t0=10 * dt, k0=10)
    w2 = LBMWorker(str(tmp_path))
    x, v = circle(CENTRE, 4e-6, 30000.0, 0.0, vel=(0.05, 0.01))
    msg = setup_message(channel_fluid(25), x, v)
    msg.fields["restart"] = ref
    assert w2.setup(msg)["step"] == 10
    b, _, _ = _advance(w2, dt, 5, t0=10 * dt, k0=10)
    assert np.array_equal(a["f"], b["f"])


def test_open_surface_is_refused():
    w = LBMWorker(None)
    x = np.array([[1e-5, 1e-5], [2e-5, 1e-5]])
    msg = setup_message(channel_fluid(25), x, np.zeros_like(x))
    msg.fields["surfaces"][0]["closed"] = False
    with pytest.raises(SetupError, match="open"):
        w.setup(msg)


def test_snapshot_fields(tmp_path):
    w, ready = _worker()
    w.outdir = str(tmp_path)
    _advance(w, ready["dt"], 3)
    from protocol.codec import Msg

    files, arrays = w.snapshot(
        Msg(
            "SNAPSHOT",
            1,
            (1, 0),
            fields={"index": 0, "step": 3, "t": 3 * ready["dt"], "inline": True},
        )
    )
    import h5py

    with h5py.File(files[0]) as h:
        assert h["ux"].shape == (25, 125)
    assert arrays["x"].shape == (25 * 125, 2) and np.all(np.isfinite(arrays["p"]))


@pytest.mark.slow
@pytest.mark.e2e
def test_mbs_server_runs_the_lbm_case(tmp_path):
    """``mbs-server run`` with ``fluid.model: lbm`` (the local worker is lbm-worker): case
    2 at 25 cells per width for 100 steps; the recorded force equals the worker's own."""
    import yaml

    from lbm_worker.validation import table1
    from mbs_server.output import open_results

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, "cases", "lbm_case2_fixed_cell.yaml")) as fh:
        case = yaml.safe_load(fh)
    case["fluid"]["dx"] = 2e-6
    dt = 2 * (0.5 / 3) * 4e-12 / 1e-6  # two LB steps per coupling step
    case["time"]["end"] = 100 * dt
    case["output"] = {"every": 10}
    path = tmp_path / "c2.yaml"
    path.write_text(yaml.safe_dump(case))
    out = tmp_path / "c2.h5"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    ref = table1(2, 25, t_end=100 * dt)["history"][-1]
    with open_results(out) as h:
        assert h.attrs["worker"].startswith("fsi-cosim lbm-worker")
        fx, fy = h["bodies/cell/fsi_force"][-1]
        m = h["bodies/cell/fsi_torque"][-1]
    assert np.allclose([fx, fy, m], ref[1:], rtol=1e-9)


def _free_cell(tmp_path, name, **fluid):
    """Case 3 (free neutrally buoyant cell) at 50 cells per width for 3e-5 s through
    ``mbs-server run``; returns (exit status, y (m), vy (m/s)) of the recorded run."""
    import yaml

    from mbs_server.output import open_results

    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, "cases", "lbm_case3_free_cell.yaml")) as fh:
        case = yaml.safe_load(fh)
    case["fluid"]["dx"] = 1e-6
    case["fluid"].update(fluid)
    case["time"]["end"] = 3.0e-5
    case["output"] = {"every": 1}
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(case))
    out = tmp_path / f"{name}.h5"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(path), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=180,
    )
    with open_results(out) as h:
        q = h["bodies/cell/q"][:]
        v = h["bodies/cell/v"][:]
    return r.returncode, q[:, 1], v[:, 1]


@pytest.mark.slow
def test_free_cell_is_stable(tmp_path):
    """The free neutrally buoyant cell of case 3, linearised coupling, two LB steps per
    coupling step: it lifts off the wall smoothly (y grows by 0.1-0.5 um in 3e-5 s, |vy| <
    5 cm/s). With one LB step per coupling step the undamped alternation of the virtual
    fluid inside the cell made the same case blow up (measured at 50 cells per width:
    linearised, velocities of 1e10 m/s by t = 5e-5 s; explicit, Newton failed at step 181):
    this test guards the even sub-stepping."""
    rc, y, vy = _free_cell(tmp_path, "even")
    assert rc == 0
    assert np.all(np.abs(vy) < 0.05) and 1e-7 < y[-1] - y[0] < 5e-7, (y[-1] - y[0], vy)
