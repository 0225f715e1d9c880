"""The SPH worker on MPI ranks (sph_client.parallel, docs/mpi.md): the slabs' bookkeeping, the
refusals and the missing-MPI error, and the same fluid on 1, 2 and 4 ranks.

Same results: the ranks sum each particle's neighbours in another order than one process
(a slab's cell grid starts at its own particles' bounding box, not the whole fluid's) and
add the nodal forces of the ranks' particles in rank order, so the runs differ by round-off:
measured 3e-15 (velocities, relative to the peak) after 50 steps. The bound below, 1e-12,
leaves room for that to grow over the steps; a ghost missing from the halo, a particle lost
in migration or a nodal force counted on two ranks changes the results by 1e-4 or more.

The tests that start ``mpiexec`` skip, with the reason, where mpi4py or the launcher is not
installed (``pip install '.[mpi]'``; ``make test`` installs it).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import yaml

from sph_client.parallel import MPIUnavailable, launched_ranks, world
from sph_client.parallel.slabs import Slabs, initial_cuts

ROOT = Path(__file__).resolve().parents[1]
RTOL = 1e-12


def _mpiexec() -> str | None:
    try:
        import mpi4py  # noqa: F401
    except ImportError:
        return None
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else shutil.which("mpiexec")


MPIEXEC = _mpiexec()
needs_mpi = pytest.mark.skipif(
    MPIEXEC is None, reason="mpi4py or mpiexec not installed (pip install '.[mpi]')"
)

CHANNEL = {
    "model": "sph",
    "scheme": "paper",
    "dx": 2.0e-6,
    "rho0": 1000.0,
    "mu": 1.0e-3,
    "v_ref": 1.0,
    "gravity": [3200.0, 0.0],
    "domain": {"lo": [0.0, 0.0], "hi": [100.0e-6, 50.0e-6], "periodic": [True, False]},
    "walls": [
        {"name": "bottom", "points": [[0.0, 0.0], [100.0e-6, 0.0]]},
        {"name": "top", "points": [[0.0, 50.0e-6], [100.0e-6, 50.0e-6]]},
    ],
    "initial": {"velocity": {"type": "poiseuille", "umax": 1.0, "y0": 0.0, "y1": 50.0e-6}},
}


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("NUMBA_NUM_THREADS", "1")
    for k in ("PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "PMIX_SIZE"):
        env.pop(k, None)
    return env


# -- the slabs ------------------------------------------------------------------------------
def test_slabs_own_every_position_once_and_send_the_halo_across_the_seam():
    s = Slabs([0.0, 4.0, 10.0], 0.0, 10.0, True, 1.0)
    x = np.array([0.0, 0.5, 3.99, 4.0, 9.5, 9.99])
    assert s.owner(x).tolist() == [0, 0, 0, 1, 1, 1]
    sends = s.halo_sends(0, x[:3])
    # to rank 1 on both sides: the left end shifted by the box length, the right end not
    assert [(d, m.tolist(), sh) for d, m, sh in sends] == [
        (1, [True, True, False], 10.0),
        (1, [False, False, True], 0.0),
    ]
    right = s.halo_sends(1, x[3:])
    assert [(d, m.tolist(), sh) for d, m, sh in right] == [
        (0, [True, False, False], 0.0),
        (0, [False, True, True], -10.0),
    ]
    walls = Slabs([-np.inf, 4.0, np.inf], 0.0, 10.0, False, 1.0)
    assert [d for d, _, _ in walls.halo_sends(0, x)] == [1]  # no left neighbour
    assert walls.owner(np.array([-5.0, 50.0])).tolist() == [0, 1]


def test_initial_cuts_balance_the_counts_and_a_narrow_slab_is_refused():
    x = np.concatenate([np.linspace(0, 1, 300, endpoint=False), np.linspace(1, 10, 100)])
    cuts = initial_cuts(x, 4, 0.0, 10.0, True)
    s = Slabs(cuts, 0.0, 10.0, True, 0.1)
    assert np.bincount(s.owner(x), minlength=4).tolist() == [100, 100, 100, 100]
    assert s.check() is None
    assert "halo width" in Slabs(cuts, 0.0, 10.0, True, 0.5).check()


@needs_mpi
def test_recut_by_count_from_the_summed_histogram():
    from mpi4py import MPI

    from sph_client.parallel.slabs import balanced_cuts

    x = np.concatenate([np.linspace(0.0, 2.0, 700), np.linspace(5.0, 9.0, 300)])
    s = Slabs([0.0, 5.0, 10.0], 0.0, 10.0, True, 0.1)
    assert np.bincount(s.owner(x)).tolist() == [700, 300]
    new = Slabs(balanced_cuts(MPI.COMM_SELF, x, s), 0.0, 10.0, True, 0.1)
    counts = np.bincount(new.owner(x), minlength=2)
    # 500 each to within the histogram's bin (10 / 4096 wide: one or two particles here)
    assert abs(counts[0] - 500) <= 3, counts


# -- refusals -------------------------------------------------------------------------------
def test_missing_mpi4py_is_one_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "mpi4py", None)
    monkeypatch.setenv("PMI_SIZE", "2")
    assert launched_ranks() == 2
    with pytest.raises(MPIUnavailable, match=r"pip install '\.\[mpi\]'"):
        world()


def test_worker_under_mpiexec_without_mpi4py_exits_with_the_fix():
    code = (
        "import sys; sys.modules['mpi4py'] = None\n"
        "from sph_client.cli import main\n"
        "main(['--connect', '127.0.0.1:9'])\n"
    )
    env = _env()
    env["PMI_SIZE"] = "2"
    r = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 1
    assert "mpi4py is not installed" in r.stderr and "Traceback" not in r.stderr


def test_the_recut_threshold_is_a_key_of_the_case():
    from protocol.errors import SetupError
    from sph_client import config

    assert config.parse(dict(CHANNEL)).mpi_imbalance == 0.1
    assert config.parse(dict(CHANNEL, mpi_imbalance=0.25)).mpi_imbalance == 0.25
    with pytest.raises(SetupError, match="mpi_imbalance"):
        config.parse(dict(CHANNEL, mpi_imbalance=-1.0))


def test_dummy_boundaries_are_refused_in_one_line():
    from sph_client import config
    from sph_client.parallel.integrator import unsupported

    assert unsupported(config.parse(dict(CHANNEL))) is None
    why = unsupported(config.parse(dict(CHANNEL, scheme="accurate")))
    assert "wall_model" in why and "\n" not in why


# -- the same fluid on 1, 2 and 4 ranks ---------------------------------------------------------
def _last_snapshot(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        g = f["snapshots"]
        last = g[sorted(g)[-1]]
        return {k: last[k][:] for k in ("x", "v", "rho")}


def _run(tmp_path: Path, ranks: int, steps: int = 40, env=None) -> dict:
    case = tmp_path / "channel.yaml"
    case.write_text(yaml.safe_dump(dict(CHANNEL, run={"steps": steps})))
    out = tmp_path / f"r{ranks}"
    cmd = [sys.executable, "-m", "sph_client", "run", str(case), "-o", str(out)]
    if ranks > 1:
        cmd = [MPIEXEC, "-n", str(ranks), *cmd]
    r = subprocess.run(
        cmd, env=dict(_env(), **(env or {})), capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    assert (f"on {ranks} ranks" in r.stderr) == (ranks > 1)
    res = _last_snapshot(out / "sph_fields.h5")
    res["summary"] = yaml.safe_load((out / "run.json").read_text())
    return res


def _assert_same(a: dict, b: dict) -> None:
    for k in ("x", "v", "rho"):
        scale = np.abs(a[k]).max() if k != "x" else 2.0e-6  # positions: against dx
        err = np.abs(a[k] - b[k]).max() / scale
        assert err < RTOL, (k, err)


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("one"), 1)


@needs_mpi
@pytest.mark.parametrize("ranks", [2, pytest.param(4, marks=pytest.mark.slow)])
def test_standalone_channel_on_ranks_matches_one_process(tmp_path, one_process, ranks):
    """Periodic in x (particles cross the seam and the slab ends: 40 steps at up to 1 m/s
    move them 1.4 dx), walls top and bottom; 4 ranks oversubscribe 2 cores (MPICH allows
    it)."""
    one = one_process
    many = _run(tmp_path, ranks)
    _assert_same(one, many)
    # the flow did move: a frozen fluid would match trivially
    assert np.abs(many["v"]).max() > 0.9


@needs_mpi
def test_recut_every_step_keeps_the_results(tmp_path, one_process):
    """A negative threshold recuts the slabs at every step (the particles then
    migrate a second time): the same fluid as one process."""
    many = _run(tmp_path, 2, env={"FSIC_MPI_IMBALANCE": "-1"})
    assert many["summary"]["recuts"] >= 20
    _assert_same(one_process, many)


@needs_mpi
def test_setup_on_ranks_refuses_dummy_walls_without_hanging(tmp_path):
    case = tmp_path / "accurate.yaml"
    case.write_text(yaml.safe_dump(dict(CHANNEL, scheme="accurate", run={"steps": 2})))
    cmd = [MPIEXEC, "-n", "2", sys.executable, "-m", "sph_client", "run", str(case)]
    cmd += ["-o", str(tmp_path / "out")]
    r = subprocess.run(cmd, env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode != 0
    assert "wall_model 'auto'" in r.stderr and "Traceback" not in r.stderr


# -- the coupled case: the server and a worker on 2 ranks -----------------------------------------
def _coupled(tmp_path: Path, worker: list[str], tag: str) -> dict:
    d = yaml.safe_load((ROOT / "cases" / "demo_cell_channel.yaml").read_text())
    d["time"]["end"] = 1.0e-5  # 44 coupling steps
    d["fluid"]["scheme"] = "paper"
    d.pop("reference")
    d["output"] = {"every": 1, "snapshot_interval": 5.0e-6}
    case = tmp_path / "coupled.yaml"
    case.write_text(yaml.safe_dump(d))
    out = tmp_path / f"{tag}.h5"
    wdir = tmp_path / f"w{tag}"
    wcmd = " ".join([*worker, sys.executable, "-m", "sph_client", "-v"])
    wcmd += f" --connect {{endpoint}} --outdir {wdir}"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(case), "-o", str(out), "-q"]
        + ["--worker-cmd", wcmd],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        assert f.attrs["complete"]
        res = {k: f[f"bodies/cell/{k}"][:] for k in ("fsi_force", "fsi_torque")}
        res["t"] = f["time"][:]
    res.update(_last_snapshot(wdir / "sph_fields.h5"))
    res["log"] = r.stderr
    return res


@needs_mpi
@pytest.mark.e2e
@pytest.mark.slow
def test_coupled_case_on_two_ranks_matches_one(tmp_path):
    """The README's MPI command (docs/mpi.md): the worker started as ``mpiexec -n 2
    sph-worker``, the server seeing one peer; forces and torque on the fixed cell at every
    step, and the fluid at the last snapshot, agree with one process to round-off."""
    one = _coupled(tmp_path, [], "one")
    two = _coupled(tmp_path, [MPIEXEC, "-n", "2"], "two")
    assert "on 2 MPI ranks" in two["log"] and "MPI ranks" not in one["log"]
    assert len(one["t"]) == len(two["t"]) > 40
    for k in ("fsi_force", "fsi_torque"):
        a, b = one[k], two[k]
        assert np.abs(a).max() > 0
        assert np.abs(a - b).max() < RTOL * np.abs(a).max(), k
    _assert_same(one, two)


def _pids_with(text: str) -> list[int]:
    """The worker processes (``python -m sph_client``) with ``text`` in an argument."""
    out = []
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            args = (p / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        worker = args[1:3] == [b"-m", b"sph_client"]  # not the server naming it
        if worker and any(text.encode() in a for a in args):
            out.append(int(p.name))
    return sorted(out)


@needs_mpi
@pytest.mark.e2e
@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc")
def test_a_killed_rank_ends_the_coupled_run_at_once(tmp_path):
    """SIGKILL to one of the worker's two ranks mid-run: the MPI job ends, and the server
    stops with PEER_GONE (not at the peer time-out), no rank left behind."""
    import signal
    import time

    d = yaml.safe_load((ROOT / "cases" / "demo_cell_channel.yaml").read_text())
    d["time"]["end"] = 1.0e-3
    d["fluid"]["scheme"] = "paper"
    d.pop("reference")
    d["output"] = {"every": 10, "snapshot_interval": 1.0e-5}
    case = tmp_path / "kill.yaml"
    case.write_text(yaml.safe_dump(d))
    wdir = tmp_path / "wkill"
    wcmd = f"{MPIEXEC} -n 2 {sys.executable} -m sph_client --connect {{endpoint}} --outdir {wdir}"
    srv = subprocess.Popen(
        [sys.executable, "-m", "mbs_server", "run", str(case), "-o", str(tmp_path / "k.h5")]
        + ["-q", "--worker-cmd", wcmd, "--timeout-ms", "120000"],
        env=_env(),
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        t_end = time.monotonic() + 120
        while not (wdir / "sph_fields.h5").exists() and time.monotonic() < t_end:
            time.sleep(0.1)
        time.sleep(0.5)
        ranks = _pids_with(str(wdir))
        assert len(ranks) == 2, ranks
        os.kill(ranks[-1], signal.SIGKILL)
        t0 = time.monotonic()
        _, err = srv.communicate(timeout=150)
        # well before the peer time-out (120 s here): the lost peer is seen, not waited out
        assert time.monotonic() - t0 < 60
    finally:
        if srv.poll() is None:
            srv.kill()
    assert srv.returncode == 1
    assert "PEER_GONE" in err
    assert _pids_with(str(wdir)) == []
