"""Mock worker: an analytic "fluid" behind the real worker role.

The fluid is linear drag towards a uniform stream ``U`` (m/s): each surface node carries the
force of its tributary length ``l_i`` (half of each adjacent segment),

    f_i = c * l_i * (U - v_i)            [N per unit depth]

with ``c`` a drag coefficient in N s/m^3 (force per unit depth, per unit length of surface,
per unit velocity). Its exact linearisation is ``d f_i / d v_i = -c l_i I``. SETUP selects it
with ``fluid = {"model": "mock-drag", "U": [ux, uy], "c": c, "dt": dt}``; the keys are
validated like any case input. For tests and measurements, ``delay_s`` sleeps in every
STEP, ``work_s`` spins the CPU in the fluid-only part (to measure the overlap with the
server's step), ``fsi_work_s`` in the FSI part, and ``fail_at_step`` makes the solver fail.

SPEC.md, Appendix A, defines this fluid. Run it as
``python -m protocol.mock_worker --connect HOST[:PORT]`` (or ``fsic-mock-worker``).
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time

import numpy as np

from .codec import Msg
from .errors import SetupError, SolverFailure
from .schema import DEFAULT_ENDPOINT, ErrorCode
from .worker_cli import worker_command
from .worker_session import WorkerHandler

MOCK_MODEL = "mock-drag"
#: the worker that serves this model (protocol.worker_cli): ``python -m protocol.mock_worker``,
#: whose fluid-only part (``work_s``) may overlap the server's step
WORKER_MODULE = "protocol.mock_worker"
WORKER_OVERLAP = True


def tributary_lengths(x: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Half the length of every segment, accumulated on its two nodes (m)."""
    x, segments = np.asarray(x, dtype=np.float64), np.asarray(segments)
    if segments.size and (segments.min() < 0 or segments.max() >= len(x)):
        raise IndexError(f"segment node index out of bounds for {len(x)} nodes")
    d = x.take(segments[:, 1], axis=0)
    d -= x.take(segments[:, 0], axis=0)
    half = 0.5 * np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1])
    return np.bincount(segments[:, 0], weights=half, minlength=len(x)) + np.bincount(
        segments[:, 1], weights=half, minlength=len(x)
    )


#: above this many nodes the drag is computed by one compiled pass (numba is imported lazily:
#: small runs, the tests' many short-lived workers, do not pay for its import)
NUMBA_NODES = 20_000
_drag_kernel = None


def _compiled_drag():
    global _drag_kernel
    if _drag_kernel is None:
        from numba import njit

        @njit(cache=True, nogil=True)
        def kernel(x, v, seg, ux, uy, c, f, dg):  # pragma: no cover - compiled
            dg[:] = 0.0
            for k in range(seg.shape[0]):
                a, b = seg[k, 0], seg[k, 1]
                dx = x[b, 0] - x[a, 0]
                dy = x[b, 1] - x[a, 1]
                h = 0.5 * np.sqrt(dx * dx + dy * dy)
                dg[a] += h
                dg[b] += h
            for i in range(x.shape[0]):
                cl = c * dg[i]
                f[i, 0] = cl * (ux - v[i, 0])
                f[i, 1] = cl * (uy - v[i, 1])
                dg[i] = -cl

        _drag_kernel = kernel
    return _drag_kernel


def drag_forces(x, v, segments, U, c, out=None) -> tuple[np.ndarray, np.ndarray]:
    """Nodal forces f_i = c l_i (U - v_i) (N/m) and their derivative -c l_i (N s/m^2).

    ``out``: optional (f, dg) buffers to fill (large runs reuse them: no page faults)."""
    U = np.asarray(U, dtype=np.float64)
    if len(x) >= NUMBA_NODES:
        f, dg = out if out is not None else (np.empty((len(x), 2)), np.empty(len(x)))
        _compiled_drag()(
            np.asarray(x, np.float64),
            np.asarray(v, np.float64),
            np.asarray(segments),
            float(U[0]),
            float(U[1]),
            float(c),
            f,
            dg,
        )
        return f, dg
    lengths = tributary_lengths(x, segments)
    cl = c * lengths
    v = np.asarray(v)
    f = np.empty((len(x), 2))
    np.subtract(U[0], v[:, 0], out=f[:, 0])
    np.subtract(U[1], v[:, 1], out=f[:, 1])
    f *= cl[:, None]
    return f, -cl


def _spin(seconds: float) -> None:
    """Busy CPU work (not a sleep): stands in for a solver's computation."""
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        pass


def _number(v) -> bool:
    """A finite MessagePack integer or float (not a boolean: SPEC Appendix A)."""
    return type(v) in (int, float) and math.isfinite(v)


def parse_mock_fluid(fluid: dict) -> dict:
    """Validate SETUP.fluid for the mock model; raise SetupError naming the bad key."""
    allowed = {"model", "U", "c", "dt", "fail_at_step", "delay_s", "work_s", "fsi_work_s"}
    unknown = sorted(set(fluid) - allowed)
    if unknown:
        raise SetupError(
            f"SETUP fluid key {unknown[0]!r} is not known to {MOCK_MODEL} "
            f"(known: {', '.join(sorted(allowed))})"
        )
    U = fluid.get("U", [0.0, 0.0])
    if not (isinstance(U, list) and len(U) == 2 and all(_number(u) for u in U)):
        raise SetupError(f"SETUP fluid 'U' is {U!r}, expected [ux, uy] in m/s")
    c = fluid.get("c", 1.0)
    if not _number(c) or c < 0:
        raise SetupError(f"SETUP fluid 'c' is {c!r}, expected a number >= 0 (N s/m^3)")
    dt = fluid.get("dt", 1e-3)
    if not _number(dt) or dt <= 0:
        raise SetupError(f"SETUP fluid 'dt' is {dt!r}, expected a number > 0 (s)")
    for key in ("delay_s", "work_s", "fsi_work_s"):
        val = fluid.get(key, 0.0)
        if not _number(val) or val < 0:
            raise SetupError(f"SETUP fluid {key!r} is {val!r}, expected a number >= 0 (s)")
    fail = fluid.get("fail_at_step")
    if fail is not None and (type(fail) is not int or fail < 1):
        raise SetupError(f"SETUP fluid 'fail_at_step' is {fail!r}, expected an integer >= 1")
    return {
        "U": np.array(U, float),
        "c": float(c),
        "dt": float(dt),
        "fail_at_step": fluid.get("fail_at_step"),
        "delay_s": float(fluid.get("delay_s", 0)),
        "work_s": float(fluid.get("work_s", 0)),
        "fsi_work_s": float(fluid.get("fsi_work_s", 0)),
    }


#: The fluid map's keys, key -> (unit, default, description): with :func:`parse` this module is
#: the ``mock-drag`` entry of the entry-point group ``fsi_cosim.fluid_models``, by which
#: ``mbs-server validate`` and ``run`` check a case's fluid before a worker starts.
SCHEMA: dict[str, tuple[str, object, str]] = {
    "model": ("-", "required", f"must be '{MOCK_MODEL}'"),
    "U": ("m/s", [0.0, 0.0], "the uniform stream [ux, uy]"),
    "c": (
        "N s/m^3",
        1.0,
        "drag coefficient: force per unit depth, per unit length of surface, "
        "per unit velocity (>= 0)",
    ),
    "dt": ("s", 1e-3, "the worker's step (READY.dt_stable; > 0)"),
    "fail_at_step": ("-", None, "tests: the solver fails at this step"),
    "delay_s": ("s", 0.0, "tests: sleep in every STEP"),
    "work_s": ("s", 0.0, "measurements: CPU work in the fluid-only part of every step"),
    "fsi_work_s": ("s", 0.0, "measurements: CPU work in the FSI part of every step"),
}


def parse(fluid: dict) -> dict:
    """The ``fsi_cosim.fluid_models`` entry: :func:`parse_mock_fluid`."""
    return parse_mock_fluid(fluid)


class MockDragWorker(WorkerHandler):
    """The analytic linear-drag fluid as a :class:`WorkerHandler`."""

    name = "fsi-cosim mock-worker"
    impl_version = "1.0"
    capabilities = ("linearization", "snapshot", "checkpoint", "subcycling", "rollback")

    def __init__(self, outdir: str | None = None):
        self.outdir = outdir
        self.params: dict = {}
        self.segments = np.zeros((0, 2), np.int64)
        self.x = self.v = None
        self._buffers = None
        self.step_done = 0
        self._start = None  # (x, v, step) at the start of the current step ('rollback')

    def setup(self, msg: Msg) -> dict:
        fluid = msg["fluid"]
        if fluid.get("model") != MOCK_MODEL:
            raise SetupError(
                f"SETUP fluid 'model' is {fluid.get('model')!r}; this worker "
                f"implements only {MOCK_MODEL!r}",
                ErrorCode.UNSUPPORTED,
            )
        self.params = parse_mock_fluid(fluid)
        self.segments = np.array(msg["segments"], dtype=np.int64)
        self.x, self.v = msg["x"], msg["v"]  # read-only views of the received frames
        self.substeps = int(msg["substeps"])
        if "restart" in msg.fields:
            self.step_done = self._restore(msg["restart"])
        dt_stable = self.params["dt"]
        dt = msg["dt"] if msg["dt"] > 0 else dt_stable
        return {
            "dt": dt,
            "dt_stable": dt_stable,
            "n_particles": 0,
            "step": self.step_done,
            "info": {"model": MOCK_MODEL, "c": self.params["c"], "U": self.params["U"].tolist()},
            "arrays": self._forces(self.x, self.v, linearization=True),
        }

    def prepare_step(self) -> None:
        """The mock's "fluid-only part": ``work_s`` seconds of busy CPU work per sub-step (to
        measure that it overlaps the server's structural step)."""
        _spin(self.params.get("work_s", 0.0) * self.substeps)

    def step(self, msg: Msg) -> dict:
        p = self.params
        if p["fail_at_step"] is not None and msg["step"] >= p["fail_at_step"]:
            raise SolverFailure(f"mock fluid told to fail at step {p['fail_at_step']}")
        if p["delay_s"]:
            time.sleep(p["delay_s"])
        _spin(p["fsi_work_s"])
        lin = bool(msg.get("linearization"))
        k = self.substeps
        if k == 1:
            out = self._forces(msg["x"], msg["v"], lin)
        else:  # SPEC 6.5: surfaces move linearly over the sub-steps, forces are averaged
            x0, v0, x1, v1 = self.x, self.v, msg["x"], msg["v"]
            out = {"f": np.zeros_like(x0)}
            diag = np.zeros(len(x0))
            for j in range(1, k + 1):
                s = j / k
                f, d = drag_forces(
                    x0 + s * (x1 - x0),
                    v0 + s * (v1 - v0),
                    self.segments,
                    self.params["U"],
                    self.params["c"],
                )
                out["f"] += f / k
                diag += s * d / k
            if lin:
                out.update(self._blocks(diag))
        self.x, self.v = msg["x"], msg["v"]  # kept by reference, no copy
        self.step_done = msg["step"]
        return out

    def save_step_start(self, msg: Msg) -> None:
        """SPEC 21: the drag has no state but the surface at t_n (sub-cycling's start)."""
        self._start = (self.x, self.v, self.step_done)

    def restore_step_start(self, msg: Msg) -> None:
        self.x, self.v, self.step_done = self._start

    def _forces(self, x, v, linearization: bool) -> dict:
        # Large runs reuse two output buffers: safe, because the server has received this
        # FORCES before it sends the STEP that makes us overwrite them (lock-step).
        if self._buffers is None and len(x) >= NUMBA_NODES:
            self._buffers = (np.empty((len(x), 2)), np.empty(len(x)))
        f, dfdv_diag = drag_forces(
            x, v, self.segments, self.params["U"], self.params["c"], out=self._buffers
        )
        out = {"f": f}
        if linearization:
            out.update(self._blocks(dfdv_diag))
        return out

    @staticmethod
    def _blocks(diag: np.ndarray) -> dict:
        """dfdv arrays of a per-node isotropic derivative diag_i I."""
        idx = np.arange(len(diag), dtype=np.int32)
        return {
            "dfdv_rows": idx,
            "dfdv_cols": idx,
            "dfdv": diag[:, None, None] * np.eye(2)[None, :, :],
        }

    def snapshot(self, msg: Msg):
        files = []
        if self.outdir:
            path = os.path.join(self.outdir, f"mock_snapshot_{msg['index']:05d}.npz")
            np.savez(path, x=self.x, v=self.v, t=msg["t"])
            files.append(path)
        arrays = {}
        if msg.get("inline"):  # a fluid without particles: P = 0 (SPEC 9.2, 1.1)
            arrays = {
                "x": np.zeros((0, 2)),
                "v": np.zeros((0, 2)),
                "rho": np.zeros(0),
                "p": np.zeros(0),
            }
        return files, arrays

    def checkpoint(self, msg: Msg):
        d = self.outdir or tempfile.gettempdir()
        path = os.path.join(d, f"mock_checkpoint_{os.getpid()}_{msg['index']:05d}.json")
        with open(path, "w") as fh:
            json.dump({"step": self.step_done, "t": msg["t"]}, fh)
        return path, os.path.getsize(path)

    def _restore(self, ref: str) -> int:
        """Read a checkpoint of ours: only files named like ours in our checkpoint folder."""
        folder = os.path.realpath(self.outdir or tempfile.gettempdir())
        path = os.path.realpath(ref)
        name = os.path.basename(path)
        if os.path.dirname(path) != folder or not (
            name.startswith("mock_checkpoint_") and name.endswith(".json")
        ):
            raise SetupError(
                f"SETUP 'restart' {ref!r} is not a checkpoint of this worker "
                f"(expected {folder}/mock_checkpoint_*.json)"
            )
        try:
            with open(ref) as fh:
                return int(json.load(fh)["step"])
        except (OSError, ValueError, KeyError) as exc:
            raise SetupError(f"SETUP 'restart' {ref!r} cannot be read: {exc}") from None


main = worker_command(
    "mock-worker",
    MockDragWorker.impl_version,
    MockDragWorker,
    overlap=True,
    connect_default=DEFAULT_ENDPOINT,
    outdir_default=None,
    doc="Mock SPH worker: linear drag towards a uniform stream (protocol testing).",
)


if __name__ == "__main__":
    main()
