"""The SPH worker (sph_client.worker) in the protocol, and the standalone mode."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from fsi_common.messages import setup_message, step_message
from protocol.errors import SetupError
from sph_client.cli import FLUID_MODELS, fluid_model
from sph_client.worker import SPHWorker

PY = sys.executable
CASE = Path(__file__).resolve().parents[1] / "sph_client" / "cases" / "conformance.yaml"


def _fluid():
    with open(CASE) as fh:
        return yaml.safe_load(fh)


def _disc(t, n=16, R=1e-3, V=(0.05, -0.02), om=3.0):
    ph = 2 * np.pi * np.arange(n) / n + om * t
    r = R * np.stack([np.cos(ph), np.sin(ph)], 1)
    return np.asarray(V) * t + r, np.asarray(V) + om * np.stack([-r[:, 1], r[:, 0]], 1)


def _worker(tmp_path, dt=1e-3, n=16, **fluid):
    w = SPHWorker(str(tmp_path))
    x, v = _disc(0.0, n)
    seg = np.stack([np.arange(n), (np.arange(n) + 1) % n], 1)
    fm = _fluid()
    fm.update(fluid)
    ready = w.setup(setup_message(fm, x, v, seg, closed=True, dt=dt))
    return w, ready


def test_registered_as_the_sph_model():
    assert "sph" in FLUID_MODELS and fluid_model("sph") is SPHWorker


def test_ready_fields_and_substeps(tmp_path):
    w, ready = _worker(tmp_path)
    assert ready["dt"] == 1e-3
    assert 0 < ready["dt_stable"] < 1e-3
    assert ready["n_particles"] == w.model.n_particles > 400
    assert ready["info"]["substeps"] == int(np.ceil(1e-3 / ready["dt_stable"]))
    x = w.model.integrator.ordered()["x"]
    assert np.all(np.hypot(x[:, 0], x[:, 1]) > 1e-3)  # the closed surface is a solid


@pytest.mark.parametrize("dt, k", [(0.0, 3), (1e-3, 4), (1e-3, 1)])
def test_substeps_are_a_multiple_of_setups(tmp_path, dt, k):
    """SETUP substeps k: n sub-steps per coupling step, a multiple of k, none longer than the
    stable step; with dt = 0 the coupling step is k stable steps."""
    w = SPHWorker(str(tmp_path))
    x, v = _disc(0.0)
    seg = np.stack([np.arange(16), (np.arange(16) + 1) % 16], 1)
    ready = w.setup(setup_message(_fluid(), x, v, seg, closed=True, dt=dt, substeps=k))
    n, st = ready["info"]["substeps"], ready["dt_stable"]
    assert n % k == 0 and ready["dt"] / n <= st * (1 + 1e-12)
    if dt == 0.0:
        assert n == k and ready["dt"] == pytest.approx(k * st, rel=1e-12)
    else:
        assert ready["dt"] == dt and ready["dt"] / (n - k) > st  # the smallest such multiple
    assert "subcycling" in SPHWorker.capabilities


def _two_steps(w, dt):
    for k in (1, 2):
        w.prepare_step()
        w.prepare_step()  # idempotent: the session calls it again after SNAPSHOT
        x, v = _disc(k * dt)
        out = w.step(step_message(k, k * dt, dt, x, v, linearization=True))
    return out


def test_step_returns_forces_and_exact_linearization(tmp_path):
    w, ready = _worker(tmp_path, scheme="paper", traction_correction=False)
    dt = ready["dt"]
    out = _two_steps(w, dt)
    f = out["f"]
    assert f.shape == (16, 2) and np.all(np.isfinite(f)) and np.abs(f).max() > 0
    rows, cols, blocks = out["dfdv_rows"], out["dfdv_cols"], out["dfdv"]
    # one block per node pair of the closed 16-gon: each node with itself and its neighbours
    assert rows.dtype == np.int32 and len(rows) == len(cols) == len(blocks) == 3 * 16
    assert len(set(zip(rows.tolist(), cols.tolist(), strict=True))) == 3 * 16
    assert np.all(blocks[:, 0, 1] == 0) and np.all(blocks[:, 0, 0] == blocks[:, 1, 1])
    assert np.all(blocks[rows == cols, 0, 0] <= 0)  # added damping
    assert out["fields"]["wall_fluid_s"] >= 0 and out["fields"]["wall_fsi_s"] >= 0
    # with the traction correction: the same forces plus the correction's,
    # and its skew blocks added, one block per node pair
    w2, _ = _worker(tmp_path / "tc", scheme="paper", traction_correction=True)
    out2 = _two_steps(w2, dt)
    n_sub = w2.n_sub
    x, v = _disc(2 * dt)
    x1, v1 = _disc(dt)
    tc = w2.model.traction
    extra = np.mean([tc.forces(v1 + k / n_sub * (v - v1)) for k in range(1, n_sub + 1)], axis=0)
    np.testing.assert_allclose(out2["f"], f + extra, rtol=1e-9, atol=1e-12 * np.abs(f).max())

    def dense(o):
        D = np.zeros((32, 32))
        for r, c, b in zip(o["dfdv_rows"], o["dfdv_cols"], o["dfdv"], strict=True):
            D[2 * r : 2 * r + 2, 2 * c : 2 * c + 2] += b
        return D

    r, c, b = tc.linearization()
    D_tc = dense({"dfdv_rows": r, "dfdv_cols": c, "dfdv": b * (n_sub + 1) / (2 * n_sub)})
    np.testing.assert_allclose(dense(out2), dense(out) + D_tc, atol=1e-12 * np.abs(D_tc).max())
    pairs = set(zip(out2["dfdv_rows"].tolist(), out2["dfdv_cols"].tolist(), strict=True))
    assert len(pairs) == len(out2["dfdv_rows"])


@pytest.mark.parametrize("traction", [True, False])
def test_one_sub_step_path_is_the_general_one_bit_for_bit(tmp_path, traction):
    """One fluid sub-step per coupling step without dummy solids (dt auto) takes a compiled
    path for f and dfdv: the same numbers, to the last bit, as the general sub-step loop."""
    outs = []
    for fused in (True, False):
        w = SPHWorker(str(tmp_path / str(fused)))
        x, v = _disc(0.0)
        seg = np.stack([np.arange(16), (np.arange(16) + 1) % 16], 1)
        w.setup(
            setup_message(
                _fluid() | {"scheme": "paper", "traction_correction": traction},
                x,
                v,
                seg,
                closed=True,
                dt=0.0,
            )
        )
        assert w.n_sub == 1 and w.model.solids is None
        assert (w.model.traction is not None) == traction
        w.fused = fused
        dt = w.dt
        run = []
        for k in (1, 2, 3):
            w.prepare_step()
            x, v = _disc(k * dt)
            run.append(w.step(step_message(k, k * dt, dt, x, v, linearization=k != 2)))
        outs.append(run)
    for a, b in zip(*outs, strict=True):
        assert a.keys() == b.keys()
        for key in ("f", "dfdv_rows", "dfdv_cols", "dfdv"):
            if key in a:
                assert a[key].dtype == b[key].dtype and a[key].shape == b[key].shape
                assert np.array_equal(a[key], b[key]), key
    assert np.abs(outs[0][0]["f"]).max() > 0 and "dfdv" not in outs[0][1]
    assert np.abs(outs[0][2]["dfdv"]).max() > 0


def test_snapshot_after_prepare_describes_the_completed_step(tmp_path):
    w, ready = _worker(tmp_path)
    dt = ready["dt"]
    w.prepare_step()
    x, v = _disc(dt)
    w.step(step_message(1, dt, dt, x, v))
    from protocol.codec import Msg

    snap = Msg("SNAPSHOT", 9, (1, 0), fields={"index": 0, "step": 1, "t": dt, "inline": True})
    _, before = w.snapshot(snap)
    w.prepare_step()
    files, after = w.snapshot(snap)
    for k in ("x", "v", "rho", "p"):
        scale = np.abs(before[k]).max()
        assert np.allclose(after[k], before[k], rtol=0, atol=1e-11 * scale), k
    h5, xdmf = files
    with h5py.File(h5) as f:
        g = f["snapshots/00000"]
        assert g["x"].shape == before["x"].shape and g.attrs["step"] == 1
    text = Path(xdmf).read_text()
    import xml.etree.ElementTree as ET

    grid = ET.fromstring(text).find("Domain/Grid/Grid")  # well-formed XDMF, one grid per snapshot
    assert grid.find("Topology").get("NumberOfElements") == str(len(before["x"]))
    assert "Polyvertex" in text and 'GeometryType="XY"' in text and "00000/rho" in text


@pytest.mark.parametrize(
    "extra",
    [{}, {"p_transport": 50.0}, {"solid_model": "dummy"}],
    ids=["default", "transport-velocity", "dummy-solid"],
)
def test_checkpoint_and_restart_continue_the_run(tmp_path, extra):
    """The restarted worker's next step equals the uninterrupted one, also with the transport
    velocity, whose shift sums the checkpoint must carry."""
    from protocol.codec import Msg

    w, ready = _worker(tmp_path, **extra)
    dt = ready["dt"]
    for k in (1, 2):
        w.prepare_step()
        w.step(step_message(k, k * dt, dt, *_disc(k * dt)))
    w.prepare_step()
    ref, nbytes = w.checkpoint(
        Msg("CHECKPOINT", 5, (1, 0), fields={"index": 0, "step": 2, "t": 2 * dt})
    )
    assert nbytes > 0
    f3 = w.step(step_message(3, 3 * dt, dt, *_disc(3 * dt)))["f"]
    # a new worker restarting from the checkpoint gives the same step 3
    w2 = SPHWorker(str(tmp_path))
    x, v = _disc(2 * dt)
    msg = setup_message(
        dict(_fluid(), **extra),
        x,
        v,
        np.stack([np.arange(16), (np.arange(16) + 1) % 16], 1),
        closed=True,
        dt=dt,
    )
    msg.fields["restart"] = ref
    assert w2.setup(msg)["step"] == 2
    w2.prepare_step()
    g3 = w2.step(step_message(3, 3 * dt, dt, *_disc(3 * dt)))["f"]
    err = np.abs(g3 - f3).max() / np.abs(f3).max()
    assert np.allclose(g3, f3, rtol=1e-8, atol=1e-10 * np.abs(f3).max()), err


@pytest.mark.parametrize(
    "bad, needle",
    [
        ({"dx": -1.0}, "'dx' is -1.0"),
        ({"bogus": 1}, "'bogus' is not known"),
        ({"viscosity": "laminar"}, "'viscosity'"),
        ({"domain": {"lo": [0, 0], "hi": [1e-3, 1e-3], "periodic": [True, False]}}, "periodic"),
    ],
)
def test_bad_fluid_map_names_the_key(tmp_path, bad, needle):
    fluid = dict(_fluid(), **bad)
    w = SPHWorker(str(tmp_path))
    x, v = _disc(0.0)
    with pytest.raises(SetupError, match=needle.replace("[", r"\[")):
        w.setup(setup_message(fluid, x, v, [[0, 1]]))


@pytest.mark.slow
@pytest.mark.e2e
def test_embedded_run_with_the_mock_server(tmp_path):
    """The real two-process path: mock server, sph-worker, linearisation, snapshots and a
    checkpoint; every reply validated by the server role."""
    r = subprocess.run(
        [
            PY,
            "-m",
            "protocol.mock_server",
            "--embedded",
            "--steps",
            "12",
            "--nodes",
            "16",
            "--linearization",
            "--snapshot-every",
            "4",
            "--checkpoint-at",
            "6",
            "--fluid",
            str(CASE),
            "--worker-cmd",
            f"{PY} -m sph_client --connect {{endpoint}} --outdir {tmp_path}",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "12 steps with worker 'fsi-cosim sph-worker'" in r.stderr
    assert "all replies valid" in r.stderr and "3 snapshots, 1 checkpoints" in r.stderr
    assert (tmp_path / "sph_fields.h5").exists() and (tmp_path / "sph_fields.xdmf").exists()


@pytest.mark.slow
@pytest.mark.e2e
def test_standalone_run_subcommand(tmp_path):
    case = dict(_fluid())
    case["run"] = {"steps": 20, "snapshot_every": 10}
    path = tmp_path / "blob.yaml"
    path.write_text(yaml.safe_dump(case))
    out = tmp_path / "out"
    r = subprocess.run(
        [PY, "-m", "sph_client", "run", str(path), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "particle-steps/s" in r.stderr
    with h5py.File(out / "sph_fields.h5") as f:
        assert sorted(f["snapshots"]) == ["00000", "00001", "00002"]
    summary = json.loads((out / "run.json").read_text())
    assert summary["steps"] == 20
    assert 0 < 20 * summary["step_median_s"] <= 2 * summary["loop_s"]
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(dict(case, run={"stepz": 3})))
    r = subprocess.run(
        [PY, "-m", "sph_client", "run", str(bad)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode != 0 and "'stepz' is not known" in r.stderr
    assert "Traceback" not in r.stderr
