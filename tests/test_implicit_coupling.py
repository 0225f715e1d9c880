"""Implicit (strong) coupling end to end: mbs-server sub-iterating steps with a real worker
(FSIC 1.2 ``rollback``), against the exact linear-drag oscillator, a worker without the
capability, and a light disc in an LBM channel (the added-mass instability of the weak
scheme)."""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml
from test_mbs_coupled import _case, oscillator_reference

pytestmark = [pytest.mark.e2e]

ROOT = Path(__file__).resolve().parents[1]
LIGHT = ROOT / "cases" / "light_disc_channel.yaml"
#: the light disc of the mock-drag tests: c P dt / m = 3.1, the explicit scheme diverges
LIGHT_MOCK = {"bodies__0__mass": 1e-4, "bodies__0__inertia": 5e-9, "time__end": 0.02}


def _read(out: Path):
    with h5py.File(out, "r") as f:
        return (
            f["time"][:],
            f["bodies/disc/q"][:, 0],
            f["bodies/disc/v"][:, 0],
            f["coupling/iterations"][:],
            dict(f["coupling"].attrs),
            f.attrs["coupling"],
        )


@pytest.mark.slow
@pytest.mark.parametrize("acc", ["iqn-ils", "aitken", "constant"])
def test_implicit_light_disc_matches_the_exact_oscillator(tmp_path, run_case, acc):
    """The linear drag is a linear fixed point: the sub-iterations converge to the step's
    implicit (backward) drag, the same as the linearized scheme's and close to the exact
    solution, where the explicit scheme diverges (test_mbs_coupled)."""
    implicit = {"acceleration": acc, "tol": 1e-10, "relaxation": 0.2, "max_iterations": 200}
    case = _case(tmp_path, solver__coupling="implicit", solver__implicit=implicit, **LIGHT_MOCK)
    out = tmp_path / "implicit.h5"
    r = run_case(case, out)
    assert r.returncode == 0, r.stderr
    t, x, _, its, attrs, how = _read(out)
    assert how == "implicit"
    lin = _case(tmp_path, "lin.yaml", solver__coupling="linearized", **LIGHT_MOCK)
    assert run_case(lin, tmp_path / "lin.h5").returncode == 0
    _, x_lin, *_ = _read(tmp_path / "lin.h5")
    ref, x_eq = oscillator_reference(t, m=1e-4)
    assert np.max(np.abs(x - x_lin)) < 1e-8 * x_eq  # both: f(v_{n+1}) in the step
    assert np.max(np.abs(x - ref)) < 1e-2 * x_eq
    assert its[0] == 1 and np.all(its[1:] >= 2)  # (the initial state: one "iteration")
    assert attrs["steps"] == len(t) - 1 and attrs["iterations_total"] == its[1:].sum()
    if acc == "iqn-ils":  # one unknown per node pair really: a few iterations
        assert its[1:].mean() <= 4


@pytest.mark.slow
def test_worker_without_rollback_is_refused_in_one_line(tmp_path, run_case):
    """A 1.0-like worker (protocol.conformance.peer: no 'rollback'): one clear line, no
    hang; with solver.implicit.fallback the run goes on linearized, with a warning."""
    peer = f"{sys.executable} -m protocol.conformance.peer --connect {{endpoint}}"
    case = _case(tmp_path, solver__coupling="implicit", time__end=0.005)
    r = run_case(case, tmp_path / "x.h5", "--worker-cmd", peer, timeout=120)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    server = [ln for ln in r.stderr.splitlines() if ln.startswith("mbs-server")]
    assert len(server) == 1 and "UNSUPPORTED" in server[0] and "rollback" in server[0], r.stderr
    fb = _case(
        tmp_path,
        "fb.yaml",
        solver__coupling="implicit",
        solver__implicit={"fallback": True},
        time__end=0.005,
    )
    r = run_case(fb, tmp_path / "fb.h5", "--worker-cmd", peer, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "coupling linearized instead" in r.stderr
    with h5py.File(tmp_path / "fb.h5", "r") as f:
        assert f.attrs["coupling"] in ("linearized", "explicit")


@pytest.mark.slow
def test_max_iterations_is_an_error_naming_the_step_or_a_warning(tmp_path, run_case):
    base = {"acceleration": "constant", "relaxation": 0.05, "max_iterations": 3, "tol": 1e-12}
    case = _case(tmp_path, solver__coupling="implicit", solver__implicit=base, **LIGHT_MOCK)
    r = run_case(case, tmp_path / "e.h5")
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "step 1 at t = " in r.stderr and "did not converge in 3 sub-iterations" in r.stderr
    warn = dict(base, on_max_iterations="warn")
    case = _case(tmp_path, "w.yaml", solver__coupling="implicit", solver__implicit=warn)
    r = run_case(case, tmp_path / "w.h5")
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("did not converge") == 1, r.stderr  # one warning line
    with h5py.File(tmp_path / "w.h5", "r") as f:
        assert f["coupling"].attrs["unconverged_steps"] == f["coupling"].attrs["steps"]


def _light_lbm(tmp_path: Path, name: str, coupling: str, density: float, **implicit) -> Path:
    c = yaml.safe_load(LIGHT.read_text())
    c["time"]["end"] = 4.0e-5  # 30 steps
    c["bodies"][0]["density"] = density
    c["solver"]["coupling"] = coupling
    c["solver"]["implicit"].update(implicit)
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(c))
    return p


@pytest.mark.slow
@pytest.mark.parametrize("density", [100.0, 10.0])  # rho_s / rho_f = 0.1, 0.01
def test_light_disc_in_lbm_channel_weak_diverges_implicit_converges(tmp_path, run_case, density):
    """The added mass is 10 (100) times the disc's: the explicit scheme runs away within a few
    steps; the implicit one is stable, and its trajectory converges to the tight-tolerance
    run as the tolerance shrinks."""
    r = run_case(_light_lbm(tmp_path, "explicit", "explicit", density), tmp_path / "ex.h5")
    assert r.returncode == 1 and "runs away" in r.stderr, r.stderr
    runs = {}
    for tol in (1e-2, 1e-4, 1e-9):
        out = tmp_path / f"tol{tol:g}.h5"
        r = run_case(_light_lbm(tmp_path, f"tol{tol:g}", "implicit", density, tol=tol), out)
        assert r.returncode == 0, r.stderr
        runs[tol] = _read(out)
    t, x_ref, v_ref, its, _, _ = runs[1e-9]
    assert len(t) == 31 and np.all(np.isfinite(v_ref)) and v_ref[-1] > 0
    # pushed from rest: the velocity grows, far below the speed without the fluid's inertia
    F, m = 2.0e-4, density * np.pi * (8e-6) ** 2
    assert v_ref[-1] < 0.2 * F / m * t[-1]
    tols = (1e-2, 1e-4)
    errs = [np.max(np.abs(runs[tol][2] - v_ref)) for tol in tols]
    # smaller as the tolerance shrinks (measured: 1.1e-7 and 6.9e-9 m/s at 0.1; tol 1e-3
    # stops at the same iterate as 1e-2), each within its tolerance of the velocity scale
    assert errs[1] < errs[0], errs
    for tol, err in zip(tols, errs, strict=True):
        assert err <= tol * np.max(np.abs(v_ref)), (tol, errs)
    assert its[1:].mean() <= 12  # tol 1e-9, IQN-ILS


CASE4 = ROOT / "cases" / "paper_case4_deformable_cell_implicit.yaml"


def _case4(tmp_path: Path, name: str, coupling: str, damping: float, end: float) -> Path:
    c = yaml.safe_load(CASE4.read_text())
    c["fluid"]["dx"] = 2.0e-6  # 25 per width
    c["time"]["end"] = end
    c["bodies"][0]["damping"] = damping
    c["solver"]["coupling"] = coupling
    c["output"] = {"every": 1}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(c))
    return p


@pytest.mark.slow
def test_case4_sph_without_damping_implicit_agrees_with_the_damped_run(tmp_path, run_case):
    """The shipped undamped implicit case 4 (coarse: 25 per width, 50 steps) is stable, takes
    at most 4 IQN-ILS sub-iterations per step on average, and its centroid path agrees with
    the damped, linearized run to 1 % of its displacement, its rotation to 5 %."""
    from mbs_server.measures import plane_stress_history

    end = 50 * 6.818e-8
    runs = {}
    for name, coupling, damping in (("imp", "implicit", 0.0), ("ref", "linearized", 1e-7)):
        out = tmp_path / f"{name}.h5"
        r = run_case(_case4(tmp_path, name, coupling, damping, end), out, timeout=600)
        assert r.returncode == 0, r.stderr
        runs[name] = plane_stress_history(out)
    with h5py.File(tmp_path / "imp.h5", "r") as f:
        a = f["coupling"].attrs
        assert f.attrs["coupling"] == "implicit"
        assert a["unconverged_steps"] == 0 and a["iterations_total"] / a["steps"] <= 4
    imp, ref = runs["imp"], runs["ref"]
    assert len(imp["t"]) == len(ref["t"]) >= 50
    moved = np.hypot(ref["x"] - ref["x"][0], ref["y"] - ref["y"][0])
    dc = np.hypot(imp["x"] - ref["x"], imp["y"] - ref["y"])
    assert np.max(dc) < 1e-2 * moved[-1], (np.max(dc), moved[-1])
    # the rotation: within 5 % over these first steps (measured 3.9 %: the weak scheme's
    # start-up lag and the undamped surface modes; 0.2 % of 2.4 rad after 734 steps,
    # docs/validation.md "Case 4 without damping")
    turned = np.max(np.abs(ref["theta"] - ref["theta"][0]))
    assert np.max(np.abs(imp["theta"] - ref["theta"])) < 5e-2 * turned


@pytest.mark.slow
@pytest.mark.parametrize("scheme", ["paper", "accurate"])
def test_sub_iterations_of_a_held_cell_leave_the_sph_fluid_as_one_step(tmp_path, run_case, scheme):
    """The rigid cell of cases/demo_cell_channel.yaml (25 per width) held in place: every
    sub-iteration sends the same surfaces, so 3 forced sub-iterations a step (each redo
    from the SPH worker's kept state: after the first half, with force fields; dummy solids
    and walls with the accurate scheme) must give, step by step, the fluid forces of the
    linearized run, which steps the fluid once: bit for bit with force fields. The held
    cell's velocity is the round-off of the locks' solve (5e-20 m/s), which differs at 3e-19
    m/s between the two runs (the MBS steps with other forces); the dummy solids see it in
    the last bits of the torque (measured 6e-16 of it), so there the forces agree to 1e-12."""
    base = yaml.safe_load((ROOT / "cases" / "demo_cell_channel.yaml").read_text())
    base.pop("reference", None)
    base["fluid"]["scheme"] = scheme
    base["time"]["end"] = 6.0e-6  # 28 steps
    base["output"] = {"every": 1}
    forced = {
        "acceleration": "constant",
        "relaxation": 0.5,
        "tol": 1e-300,  # never met: 3 sub-iterations, each with other forces f_k
        "max_iterations": 3,
        "on_max_iterations": "warn",
    }
    got = {}
    for coupling in ("linearized", "implicit"):
        c = yaml.safe_load(yaml.safe_dump(base))
        c["solver"] = {"coupling": coupling, "implicit": forced}
        p = tmp_path / f"{coupling}.yaml"
        p.write_text(yaml.safe_dump(c))
        out = tmp_path / f"{coupling}.h5"
        r = run_case(p, out, timeout=300)
        assert r.returncode == 0, r.stderr
        with h5py.File(out, "r") as f:
            got[coupling] = {k: f[f"bodies/cell/{k}"][:] for k in ("fsi_force", "fsi_torque")}
            if coupling == "implicit":
                assert np.all(f["coupling/iterations"][1:] == 3)
    lin, imp = got["linearized"], got["implicit"]
    assert len(lin["fsi_force"]) > 20 and np.abs(lin["fsi_force"][-1]).max() > 0
    for k in lin:
        if scheme == "paper":
            assert np.array_equal(imp[k], lin[k]), f"{k}: the redos changed the fluid"
        else:
            scale = np.abs(lin[k]).max()
            np.testing.assert_allclose(imp[k], lin[k], rtol=0, atol=1e-12 * scale, err_msg=k)
