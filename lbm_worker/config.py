"""The ``lbm`` fluid map (SETUP ``fluid``), validated.

Every key, its unit and default is listed in :data:`SCHEMA` (and in docs/lbm.md). Keys that
mean the same as in the SPH map (:mod:`sph_client.config`) have the same name and unit. A bad
value raises :class:`protocol.errors.SetupError` naming the key, the value and what is
allowed; unknown keys are refused, and keys of the SPH model that have no meaning on a
lattice are refused with a sentence saying so.

Lattice units: the lattice spacing ``dx`` and the LB step ``dt`` are 1, the reference density
``rho0`` is 1. The LB step follows from the relaxation time: ``nu = (tau - 1/2) dx^2 / (3 dt)``
(``c_s^2 = 1/3``), so ``dt = (tau - 1/2) dx^2 / (3 nu)`` (diffusive scaling: halving dx at fixed
tau quarters dt and halves the lattice Mach number).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from fsi_common.checks import FieldChecks
from protocol.errors import SetupError

MODEL = "lbm"
#: the worker that serves this model (protocol.worker_cli): ``python -m lbm_worker``
WORKER_MODULE = "lbm_worker"
CS = 1.0 / math.sqrt(3.0)

#: key -> (unit, default, description); "required" marks keys without a default
SCHEMA: dict[str, tuple[str, object, str]] = {
    "model": ("-", "required", "must be 'lbm'"),
    "dx": (
        "m",
        "required",
        "lattice spacing (the resolution knob); the domain lengths must be whole multiples of it",
    ),
    "domain": (
        "-",
        "required",
        "{lo: [x, y], hi: [x, y], periodic: [bool, bool]}: the box; a "
        "side that is not periodic is a no-slip wall (half-way bounce-back)",
    ),
    "rho0": ("kg/m^3", 1000.0, "reference density"),
    "mu": ("Pa s", 1.0e-3, "dynamic viscosity (> 0)"),
    "gravity": ("m/s^2", [0.0, 0.0], "body-force acceleration g (Guo forcing)"),
    "walls": (
        "-",
        [],
        "optional names and tangential velocities of the wall sides: list of "
        "{name: str, points: [[x, y], [x, y]] (a segment on a non-periodic side of the "
        "box), closed: false, velocity: [vx, vy] (m/s, tangential, default [0, 0])}",
    ),
    "tau": (
        "-",
        1.0,
        "BGK relaxation time in LB steps (> 0.5); sets the largest LB step "
        "dt = (tau - 1/2) dx^2 / (3 nu); a coupling step that is no whole multiple of it "
        "is split into equal LB steps, with tau lowered to match",
    ),
    "dt": ("s", None, "largest LB step instead of tau (tau = 1/2 + 3 nu dt / dx^2)"),
    "v_ref": (
        "m/s",
        None,
        "expected peak speed: SETUP refuses a lattice whose Mach number "
        "v_ref dt / (dx c_s) exceeds mach_max",
    ),
    "mach_max": ("-", 0.3, "largest lattice Mach number accepted for v_ref"),
    "psc_weighting": (
        "-",
        "nt",
        "'nt': Noble & Torczynski's B = eps (tau - 1/2) / ((1 - eps) + "
        "(tau - 1/2)); 'linear': B = eps (eq. 12 as printed)",
    ),
    "solid_subsamples": (
        "-",
        0,
        "0: exact polygon-cell overlap for the solid fraction eps; "
        "n > 0: n x n sub-sample points per cell",
    ),
    "fit_radius": (
        "m",
        0.0,
        "0: one affine velocity fit per body (exact for rigid bodies); R > 0: "
        "a local affine fit at each covered cell, the nodes weighted by "
        "exp(-(d / R)^2), so that a bending body's motion reaches the fluid "
        "(lbm_worker.geometry)",
    ),
    "even_substeps": (
        "-",
        True,
        "an even number of LB steps per coupling step (an odd SETUP "
        "substeps is doubled): the force then does not carry the undamped "
        "step-to-step oscillation of the virtual fluid inside a body, which made "
        "a free neutrally buoyant body unstable (lbm_worker.worker)",
    ),
    "initial": (
        "-",
        {},
        "{velocity: {type: zero | uniform (value: [vx, vy]) | poiseuille (umax, y0, y1)}}",
    ),
    "threads": ("-", None, 'numba threads; default 1 (docs/lbm.md, "Performance")'),
}

#: SPH keys that have no meaning on the lattice
SPH_ONLY = (
    "h_over_dx",
    "c0",
    "viscosity",
    "eta_over_h",
    "fill",
    "exclude",
    "wall_gap",
    "force_field",
    "scheme",
    "solid_model",
    "wall_model",
    "no_slip",
    "p_transport",
    "midpoint_torque",
    "traction_correction",
)


@dataclass
class Wall:
    name: str
    side: str  # bottom | top | left | right
    velocity: tuple[float, float] = (0.0, 0.0)


@dataclass
class LBMConfig:
    """The validated fluid map (SI units)."""

    dx: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    periodic: tuple[bool, bool]
    nx: int = 0
    ny: int = 0
    rho0: float = 1000.0
    mu: float = 1.0e-3
    gravity: tuple[float, float] = (0.0, 0.0)
    walls: list = field(default_factory=list)
    tau: float = 1.0
    v_ref: float | None = None
    mach_max: float = 0.3
    psc_weighting: str = "nt"
    solid_subsamples: int = 0
    fit_radius: float = 0.0
    even_substeps: bool = True
    velocity: dict = field(default_factory=lambda: {"type": "zero"})
    threads: int | None = None

    @property
    def nu(self) -> float:
        return self.mu / self.rho0

    @property
    def dt_max(self) -> float:
        """Largest LB step (s), from tau."""
        return (self.tau - 0.5) * self.dx * self.dx / (3.0 * self.nu)

    def wall_velocity(self, side: str) -> tuple[float, float]:
        for w in self.walls:
            if w.side == side:
                return w.velocity
        return (0.0, 0.0)


_checks = FieldChecks(SetupError)
_fail, _num, _vec = _checks.fail, _checks.number, _checks.vector


def _check_keys(d: Mapping, allowed, where: str):
    unknown = sorted(set(d) - set(allowed))
    if not where and unknown and unknown[0] in SPH_ONLY:
        raise SetupError(
            f"SETUP fluid key {unknown[0]!r} belongs to the sph model and has no "
            f"meaning for the lbm model (known: {', '.join(sorted(allowed))})",
            field=unknown[0],
        )
    _checks.known_keys(d, allowed, where, MODEL)


def _cells(length: float, dx: float, axis: str, dom) -> int:
    n = length / dx
    m = round(n)
    if m < 3 or abs(n - m) > 1e-6 * max(1.0, n):
        _fail(
            "domain",
            dom,
            f"a length in {axis} that is a whole multiple (>= 3) of dx = {dx:g} m "
            f"(it is {n:.6g} dx)",
        )
    return int(m)


def parse(fluid: Mapping) -> LBMConfig:
    """Validate the fluid map and fill in the defaults."""
    if not isinstance(fluid, Mapping):
        raise SetupError(f"SETUP fluid is {type(fluid).__name__}, expected a map", field="fluid")
    if fluid.get("model") != MODEL:
        _fail("model", fluid.get("model"), f"'{MODEL}'")
    _check_keys(fluid, SCHEMA, "")
    dx = _num(fluid, "dx", positive=True, unit="m")
    if dx is None:
        raise SetupError("SETUP fluid 'dx' is missing (lattice spacing, m)", field="dx")
    dom = fluid.get("domain")
    if not isinstance(dom, Mapping):
        _fail("domain", dom, "{lo: [x, y], hi: [x, y], periodic: [bool, bool]}")
    _check_keys(dom, ("lo", "hi", "periodic"), "domain ")
    lo = _vec(dom, "lo", unit="m")
    hi = _vec(dom, "hi", unit="m")
    if lo is None or hi is None or not (hi[0] > lo[0] and hi[1] > lo[1]):
        _fail("domain", dom, "lo and hi with hi > lo in x and y (m)")
    per = dom.get("periodic", [False, False])
    if not (
        isinstance(per, list | tuple) and len(per) == 2 and all(isinstance(p, bool) for p in per)
    ):
        _fail("domain.periodic", per, "[bool, bool]")
    cfg = LBMConfig(dx=dx, lo=lo, hi=hi, periodic=(per[0], per[1]))
    cfg.nx = _cells(hi[0] - lo[0], dx, "x", dom)
    cfg.ny = _cells(hi[1] - lo[1], dx, "y", dom)
    cfg.rho0 = _num(fluid, "rho0", 1000.0, positive=True, unit="kg/m^3")
    cfg.mu = _num(fluid, "mu", 1.0e-3, positive=True, unit="Pa s")
    cfg.gravity = _vec(fluid, "gravity", [0.0, 0.0], unit="m/s^2")
    tau = _num(fluid, "tau", None)
    dt = _num(fluid, "dt", None, positive=True, unit="s")
    if tau is not None and dt is not None:
        raise SetupError(
            f"SETUP fluid has both 'tau' ({tau!r}) and 'dt' ({dt!r}); give one", field="dt"
        )
    if dt is not None:
        tau = 0.5 + 3.0 * cfg.nu * dt / (dx * dx)
    elif tau is None:
        tau = 1.0
    if not 0.5 < tau <= 10.0 or tau - 0.5 < 1e-3:
        key = "dt" if dt is not None else "tau"
        _fail(
            key,
            dt if dt is not None else tau,
            "a value giving a relaxation time tau in [0.501, 10] (tau = 1/2 + 3 nu dt / dx^2)",
        )
    cfg.tau = tau
    cfg.v_ref = _num(fluid, "v_ref", positive=True, unit="m/s")
    cfg.mach_max = _num(fluid, "mach_max", 0.3, positive=True)
    if cfg.mach_max > 1.0:
        _fail("mach_max", cfg.mach_max, "a number in (0, 1]")
    w = fluid.get("psc_weighting", "nt")
    if w not in ("nt", "linear"):
        _fail("psc_weighting", w, "'nt' or 'linear'")
    cfg.psc_weighting = w
    ss = fluid.get("solid_subsamples", 0)
    if not (isinstance(ss, int) and not isinstance(ss, bool) and 0 <= ss <= 64):
        _fail("solid_subsamples", ss, "an integer in [0, 64] (0: exact overlap)")
    cfg.solid_subsamples = ss
    fr = fluid.get("fit_radius", 0.0)
    if isinstance(fr, bool) or not isinstance(fr, (int, float)) or not 0.0 <= fr < math.inf:
        _fail("fit_radius", fr, "a length >= 0 (m; 0: one affine fit per body)")
    cfg.fit_radius = float(fr)
    ev = fluid.get("even_substeps", True)
    if not isinstance(ev, bool):
        _fail("even_substeps", ev, "true or false")
    cfg.even_substeps = ev
    _walls(fluid, cfg)
    _initial(fluid, cfg)
    th = fluid.get("threads")
    if th is not None and not (isinstance(th, int) and not isinstance(th, bool) and th >= 1):
        _fail("threads", th, "an integer >= 1")
    cfg.threads = th
    check_mach(cfg, cfg.dt_max)
    return cfg


def check_mach(cfg: LBMConfig, dt: float) -> None:
    """Refuse an LB step whose lattice Mach number at v_ref exceeds mach_max."""
    if cfg.v_ref is None:
        return
    ma = cfg.v_ref * dt / cfg.dx / CS
    if ma > cfg.mach_max:
        raise SetupError(
            f"SETUP fluid 'v_ref' is {cfg.v_ref!r} m/s: with dx = {cfg.dx:g} m and the LB step "
            f"{dt:.4g} s (tau = {0.5 + 3 * cfg.nu * dt / cfg.dx**2:.4g}) the lattice Mach "
            f"number is {ma:.3g} > mach_max = {cfg.mach_max:g}; lower tau (or dt) or dx",
            field="v_ref",
        )


def _walls(fluid: Mapping, cfg: LBMConfig) -> None:
    walls = fluid.get("walls", [])
    if not isinstance(walls, list):
        _fail("walls", walls, "a list of {name, points, closed, velocity}")
    sides = {
        "bottom": (1, cfg.lo[1]),
        "top": (1, cfg.hi[1]),
        "left": (0, cfg.lo[0]),
        "right": (0, cfg.hi[0]),
    }
    tol = 1e-6 * cfg.dx
    for i, w in enumerate(walls):
        if not isinstance(w, Mapping):
            _fail("walls", w, "a map {name, points, closed, velocity}")
        _check_keys(w, ("name", "points", "closed", "velocity"), "walls ")
        if w.get("closed", False) is not False:
            _fail("walls.closed", w.get("closed"), "false (a wall is a side of the lattice box)")
        pts = w.get("points")
        if not (isinstance(pts, list) and len(pts) == 2):
            _fail("walls.points", pts, "two [x, y] points (m) on a non-periodic side of the box")
        p0 = _vec({"p": pts[0]}, "p", unit="m")
        p1 = _vec({"p": pts[1]}, "p", unit="m")
        side = None
        for name, (ax, c) in sides.items():
            if abs(p0[ax] - c) <= tol and abs(p1[ax] - c) <= tol and not cfg.periodic[ax]:
                side = name
        if side is None:
            _fail(
                "walls.points",
                pts,
                "a segment on a non-periodic side of the domain box "
                f"(y = {cfg.lo[1]:g} or {cfg.hi[1]:g} m when y is not periodic, x = "
                f"{cfg.lo[0]:g} or {cfg.hi[0]:g} m when x is not periodic); the lbm model "
                "has no other walls: give solids as closed surfaces",
            )
        vel = _vec(w, "velocity", [0.0, 0.0], unit="m/s")
        ax = sides[side][0]
        if abs(vel[ax]) > 0.0:
            _fail(
                "walls.velocity",
                list(vel),
                f"a velocity tangential to the {side} wall ({'xy'[ax]} component 0)",
            )
        cfg.walls.append(Wall(str(w.get("name", f"wall{i}")), side, vel))


def _initial(fluid: Mapping, cfg: LBMConfig) -> None:
    ini = fluid.get("initial", {})
    if not isinstance(ini, Mapping):
        _fail("initial", ini, "a map {velocity}")
    _check_keys(ini, ("velocity",), "initial ")
    vel = ini.get("velocity", {"type": "zero"})
    if not isinstance(vel, Mapping) or vel.get("type") not in ("zero", "uniform", "poiseuille"):
        _fail("initial.velocity", vel, "{type: zero | uniform | poiseuille, ...}")
    kind = vel["type"]
    if kind == "zero":
        _check_keys(vel, ("type",), "initial.velocity ")
        cfg.velocity = {"type": "zero"}
    elif kind == "uniform":
        _check_keys(vel, ("type", "value"), "initial.velocity ")
        cfg.velocity = {"type": "uniform", "value": _vec(vel, "value", unit="m/s")}
        if cfg.velocity["value"] is None:
            _fail("initial.velocity.value", None, "[vx, vy] (m/s)")
    else:
        _check_keys(vel, ("type", "umax", "y0", "y1"), "initial.velocity ")
        umax = _num(vel, "umax", unit="m/s")
        y0 = _num(vel, "y0", unit="m")
        y1 = _num(vel, "y1", unit="m")
        if umax is None or y0 is None or y1 is None or y1 <= y0:
            _fail("initial.velocity", vel, "{type: poiseuille, umax (m/s), y0 < y1 (m)}")
        cfg.velocity = {"type": "poiseuille", "umax": umax, "y0": y0, "y1": y1}
