"""A redo of the SPH worker (FSIC 1.2 ``rollback``, sph_client.rollback) is a first try: a
step tried with one surface state and redone with another gives, bit for bit, the FORCES
(with dfdv) and the whole fluid state of a fresh worker that was given the second state at
once, for force fields, dummy solids, wall dummies, the free surface, the implicit viscous
solver and sub-cycling; and with one fluid sub-step per coupling step the redo skips the
fluid's first half.

The handler is driven in-process in the order of protocol.worker_session with ``rollback``
negotiated: STEP -> ``save_step_start`` (a new step) or ``restore_step_start`` (a redo) ->
``prepare_step`` -> ``step``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from fsi_common.messages import setup_message, step_message
from sph_client.worker import SPHWorker

BLOB = Path(__file__).resolve().parents[1] / "sph_client" / "cases" / "conformance.yaml"
N_NODES = 16


def _blob(**kw) -> dict:
    """The conformance suite's free-surface blob of water around a disc (24 x 24 lattice)."""
    fm = yaml.safe_load(BLOB.read_text())
    fm.update(kw)
    return fm


def _channel(**kw) -> dict:
    """The disc in a periodic channel with walls at y = -/+ 2 mm (wall dummies with the
    accurate scheme, force fields with the paper's)."""
    fm = {
        "model": "sph",
        "dx": 2.5e-4,
        "v_ref": 0.1,
        "domain": {"lo": [-3e-3, -2e-3], "hi": [3e-3, 2e-3], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[-3e-3, -2e-3], [3e-3, -2e-3]]},
            {"name": "top", "points": [[-3e-3, 2e-3], [3e-3, 2e-3]]},
        ],
        "initial": {"velocity": {"type": "uniform", "value": [0.03, 0.0]}},
    }
    fm.update(kw)
    return fm


#: (fluid map, SETUP substeps): what a redo has to put back differs between them
CASES = {
    "force_fields": (_blob(scheme="paper"), 1),
    "force_fields_delta_sph": (_blob(scheme="paper", delta_sph=0.1), 1),
    "dummy_solids": (_blob(), 1),
    "dummy_solids_gravity": (_blob(gravity=[0.0, -9.81]), 1),
    "wall_dummies_implicit_viscosity": (_channel(viscosity_solver="implicit"), 1),
    "force_fields_implicit_viscosity": (_channel(scheme="paper", viscosity_solver="implicit"), 1),
    "force_fields_substeps": (_blob(scheme="paper"), 3),
    "dummy_solids_substeps": (_channel(), 3),
}


def _disc(t):
    """The conformance suite's disc (radius 1 mm), moving and turning."""
    ph = 2 * np.pi * np.arange(N_NODES) / N_NODES + 3.0 * t
    r = 1e-3 * np.stack([np.cos(ph), np.sin(ph)], 1)
    return np.array([0.05, -0.02]) * t + r, np.array([0.05, -0.02]) + 3.0 * np.stack(
        [-r[:, 1], r[:, 0]], 1
    )


def _worker(fm: dict, substeps: int) -> tuple[SPHWorker, float]:
    w = SPHWorker(None)
    x, v = _disc(0.0)
    seg = np.stack([np.arange(N_NODES), (np.arange(N_NODES) + 1) % N_NODES], 1)
    ready = w.setup(setup_message(fm, x, v, seg, closed=True, substeps=substeps))
    return w, ready["dt"]


def _step(w: SPHWorker, n: int, dt: float, t: float, redo: bool = False) -> dict:
    """STEP n with the disc's state at time t, as the worker session calls the handler."""
    msg = step_message(n, n * dt, dt, *_disc(t), linearization=True)
    (w.restore_step_start if redo else w.save_step_start)(msg)
    w.prepare_step()
    out = w.step(msg)
    out.pop("fields")
    return out


def _objects(w: SPHWorker) -> dict:
    m = w.model
    it = m.integrator
    objs = {"integrator": it, "viscous": it.viscous, "solids": m.solids}
    objs.update(walls=m.wall_dummies, surfaces=m.surfaces, guard=m.guard)
    return {k: o for k, o in objs.items() if o is not None}


def _state(w: SPHWorker) -> dict:
    """Every array and number the fluid's objects hold (scratch buffers included)."""
    out = {"X0": w.X0, "V0": w.V0, "step_done": w.step_done}
    for tag, obj in _objects(w).items():
        for name, val in vars(obj).items():
            if isinstance(val, np.ndarray) or type(val) in (int, float, bool):
                out[f"{tag}.{name}"] = val
    for skip in ("integrator.wall_fluid_s", "integrator.wall_fsi_s"):  # wall times
        out.pop(skip, None)
    # the solver's statistics count the redone solves too
    for name in ("total_iterations", "solves"):
        out.pop(f"viscous.{name}", None)
    return out


def _assert_same(a: dict, b: dict, what: str) -> None:
    assert a.keys() == b.keys(), what
    for k in a:
        assert np.array_equal(a[k], b[k]), f"{what}: {k} differs"


@pytest.mark.parametrize("case", list(CASES))
def test_a_redo_is_a_first_try_with_its_surface_state(case):
    """Worker A tries step 2 with the disc a quarter step back, redoes it with another
    trial, then with the true state; worker B steps with the true states only. The redo's
    FORCES, the fluid state after it and the next step agree bit for bit."""
    fm, k = CASES[case]
    a, dt = _worker(fm, k)
    b, _ = _worker(fm, k)
    assert (a.n_sub == 1) == (k == 1)
    _assert_same(_step(a, 1, dt, dt), _step(b, 1, dt, dt), "step 1")
    tried = _step(a, 2, dt, 1.75 * dt)
    _step(a, 2, dt, 2.2 * dt, redo=True)
    redo = _step(a, 2, dt, 2 * dt, redo=True)
    first = _step(b, 2, dt, 2 * dt)
    assert not np.allclose(tried["f"], first["f"], rtol=1e-6, atol=0), "the trial is no test"
    _assert_same(redo, first, "the redo's FORCES")
    _assert_same(_state(a), _state(b), "the fluid after the redo")
    _assert_same(_step(a, 3, dt, 3 * dt), _step(b, 3, dt, 3 * dt), "the step after the redo")
    _assert_same(_state(a), _state(b), "the fluid after step 3")
    ca, cb = a.model.integrator.completed_state(), b.model.integrator.completed_state()
    _assert_same(ca, cb, "the checkpointed state")


@pytest.mark.parametrize("substeps", [1, 3])
def test_a_redo_skips_the_first_half_with_one_sub_step(substeps):
    """With one fluid sub-step per coupling step a redo runs the second half alone (the
    first half reads no surface state); with n sub-steps it repeats all n."""
    a, dt = _worker(_blob(scheme="paper"), substeps)
    it = a.model.integrator
    calls = []
    first_half = it.first_half
    it.first_half = lambda: (calls.append(1), first_half())[1]
    _step(a, 1, dt, dt)
    _step(a, 2, dt, 2 * dt)
    calls.clear()
    _step(a, 2, dt, 2.1 * dt, redo=True)
    assert len(calls) == (0 if substeps == 1 else a.n_sub)


def test_a_redo_without_a_kept_state_is_refused():
    a, dt = _worker(_blob(scheme="paper"), 1)
    with pytest.raises(RuntimeError, match="without a saved step start"):
        _step(a, 1, dt, dt, redo=True)
