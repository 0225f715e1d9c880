"""The fluid map: the ``fluid`` part of a case (SETUP ``fluid``), validated.

Every key, its unit and its default is listed in :data:`SCHEMA` (and in docs/sph.md). A bad
value raises :class:`protocol.errors.SetupError` naming the key, the value and what is
allowed; unknown keys are refused, so that a misspelt key cannot pass silently.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from fsi_common.checks import FieldChecks
from protocol.errors import SetupError

MODEL = "sph"
#: the worker that serves this model (protocol.worker_cli): ``python -m sph_client``, which
#: takes --overlap/--no-overlap
WORKER_MODULE = "sph_client"
WORKER_OVERLAP = True

#: The boundary-model presets (``scheme``): each a named set of the keys below, documented in
#: docs/sph.md ("Schemes"). A key given in the case overrides its preset. ``TRANSPORT`` stands
#: for the transport pressure as a fraction of rho0 c0^2 (4/9: 4000 Pa on Table 1's channel,
#: where it was measured), applied only where the fluid is confined (see :func:`confined`).
TRANSPORT = "transport"
PRESETS: dict[str, dict[str, object]] = {
    # the most accurate set measured (docs/validation.md, formerly variant sph-dwrc-tv):
    # dummy particles for the server's closed bodies and for the walls on the box's sides,
    # mirror-point no slip, viscous reactions at the pair midpoints, the transport velocity
    "accurate": {
        "solid_model": "dummy",
        "wall_model": "auto",
        "no_slip": "mirror",
        "midpoint_torque": True,
        "traction_correction": True,
        "p_transport": (TRANSPORT, 4.0 / 9.0),
    },
    # the paper's model (Schoergenhumer et al. 2013, eq. 7-8): force fields on the bodies and
    # the walls, for reproducing its results (formerly variant sph-ff)
    "paper": {
        "solid_model": "force_field",
        "wall_model": "force_field",
        "no_slip": "adami",
        "midpoint_torque": False,
        "traction_correction": False,
        "p_transport": 0.0,
    },
}
DEFAULT_SCHEME = "accurate"

#: key -> (unit, default, description); "required" marks keys without a default
SCHEMA: dict[str, tuple[str, object, str]] = {
    "model": ("-", "required", "must be 'sph'"),
    "scheme": (
        "-",
        DEFAULT_SCHEME,
        "boundary-model preset: 'accurate' (dummy-particle bodies "
        "and box walls, mirror-point no slip, midpoint torque, transport velocity where "
        "the fluid is confined) or 'paper' (the paper's force fields, eq. 7-8); the "
        "keys it sets (solid_model, wall_model, no_slip, midpoint_torque, "
        "traction_correction, p_transport) may each be given to override it",
    ),
    "dx": ("m", "required", "lattice spacing of the initial particles"),
    "domain": (
        "-",
        "required",
        "{lo: [x, y], hi: [x, y], periodic: [bool, bool]}: the box; a "
        "periodic direction repeats with the box length",
    ),
    "rho0": ("kg/m^3", 1000.0, "reference density"),
    "mu": ("Pa s", 1.0e-3, "dynamic viscosity"),
    "h_over_dx": ("-", 1.5, "smoothing length h / dx (kernel support 2h)"),
    "c0": ("m/s", None, "speed of sound; default 10 v_ref"),
    "v_ref": ("m/s", None, "expected peak speed (needed when c0 is not given)"),
    "gravity": ("m/s^2", [0.0, 0.0], "body-force acceleration g (eq. 6's f_i)"),
    "p_transport": (
        "Pa",
        "from scheme",
        "transport pressure: the particles move with the "
        "transport velocity v + dt/2 a_b of Adami, Hu & Adams (2013), a_b the "
        "acceleration this uniform pressure would give on the current particle "
        "lattice; it keeps the particles evenly spaced without entering the "
        "momentum equation (0: off; scheme 'accurate': 4/9 rho0 c0^2 where the "
        "fluid is confined, else 0; 'paper': 0)",
    ),
    "viscosity": (
        "-",
        "morris",
        "'morris' (Morris et al. 1997) or 'monaghan' (eq. 6 as read in docs/physics.md, section 1)",
    ),
    "eta_over_h": ("-", 0.01, "eta / h of the viscous term"),
    "fill": (
        "-",
        None,
        "fluid regions: list of {box: [[x0, y0], [x1, y1]]} or "
        "{polygon: [[x, y], ...]}; default: the whole domain",
    ),
    "exclude": (
        "-",
        [],
        "solid regions without a force field: list of {polygon: [...]} or "
        "{circle: {center: [x, y], radius: r}}",
    ),
    "walls": (
        "-",
        [],
        "static force-field polylines: list of {name: str, points: [[x, y], "
        "...], closed: bool (false), velocity: [vx, vy] (m/s, [0, 0])}",
    ),
    "wall_gap": (
        "dx",
        0.5,
        "lattice points closer than wall_gap dx to a wall or surface are left out",
    ),
    "initial": (
        "-",
        {},
        "{velocity: {type: zero | uniform (value: [vx, vy]) | poiseuille "
        "(umax, y0, y1)}, hydrostatic_level: y (m) or null, pack: true | false (spread the "
        "particles evenly around bodies off the lattice before the first step; confined "
        "fluid with dummy-particle boundaries only; docs/sph.md 'Packing')}",
    ),
    "force_field": (
        "-",
        {},
        "{k (N/m^2), t (N s/m^3), rc (m), rc_visc (m), frac, gauss}: "
        "any subset; the rest from the default rule",
    ),
    "solid_model": (
        "-",
        "from scheme",
        "boundary of the server's closed surfaces (bodies): "
        "'force_field' (the paper's eq. 7-8) or 'dummy' (dummy particles inside, "
        "Adami, Hu & Adams 2012); open surfaces and walls keep force fields",
    ),
    "wall_model": (
        "-",
        "from scheme",
        "boundary of the static walls: 'force_field' (the "
        "paper's eq. 7-8), 'dummy' (dummy-particle layers beyond the walls, "
        "Adami, Hu & Adams 2012; every wall must lie on a non-periodic side of the "
        "domain box) or 'auto' (dummy for the walls that lie on a side of the box, "
        "force fields for the others)",
    ),
    "no_slip": (
        "-",
        "from scheme",
        "no-slip rule of dummy particles (solid_model or "
        "wall_model 'dummy'): 'adami' (the mirrored Shepard velocity 2 u_w - v~, Adami "
        "et al. 2012) or 'mirror' (solids only, walls keep 'adami': 2 u_s - v_m with "
        "v_m the fluid "
        "velocity at the dummy's mirror point across the surface, by a linear "
        "least-squares fit, u_s the body's at the surface; after Marrone et al. "
        "2011)",
    ),
    "traction_correction": (
        "-",
        "from scheme",
        "add to the server's closed surfaces the viscous "
        "traction mu (grad v)^T n that the Morris term does not pass on "
        "(sph_client.boundaries.traction.TractionCorrection); only with "
        "'morris'",
    ),
    "midpoint_torque": (
        "-",
        "from scheme",
        "with solid_model 'dummy' and the Morris term: the "
        "viscous reaction of each dummy-fluid pair acts on the body at the "
        "pair's midpoint, near the surface, instead of at the dummy (the pair "
        "force is not central, so this changes the torque, not the force)",
    ),
    "dt": ("s", None, "fluid time step; default: the stable step"),
    "threads": ("-", None, "numba threads; default: all"),
    "mpi_imbalance": (
        "-",
        0.1,
        "on MPI ranks (docs/mpi.md): recut the slabs when the busiest rank holds more than "
        "1 + this times the mean particle count",
    ),
    # -- the viscous step (sph_client.viscous; docs/sph.md, "Viscous step") --
    "viscosity_solver": (
        "-",
        "explicit",
        "'explicit' (the viscous term in the rates; stable step <= 0.125 h^2 / nu, Morris et "
        "al. 1997) or 'implicit' (backward-Euler Morris viscosity solved by conjugate "
        "gradients after each step's last kick: no viscous step limit; only with viscosity "
        "'morris')",
    ),
    "viscous_tolerance": (
        "-",
        1.0e-6,
        "implicit viscous solve: CG stops at this residual relative to the right-hand side",
    ),
    "viscous_max_iter": ("-", 500, "implicit viscous solve: CG iterations at most per step"),
}

# -- free surfaces (issue 18, item 3; docs/sph.md, "Free surfaces") ------------------------------
#: stands for "on where the fluid has a free surface" in a preset (see :func:`confined`)
FREE_SURFACE = "free_surface"
#: delta of the density diffusion in the 'accurate' scheme where the fluid is not confined
#: (Molteni & Colagrossi 2009 and Antuono et al. 2010 use 0.1)
DELTA_FREE = 0.1
PRESETS["accurate"]["delta_sph"] = (FREE_SURFACE, DELTA_FREE)
PRESETS["paper"]["delta_sph"] = 0.0
SCHEMA["delta_sph"] = (
    "-",
    "from scheme",
    "delta of the density diffusion in the continuity equation (Molteni & Colagrossi "
    "2009, with the hydrostatic part taken out as Fourtakas et al. 2019 do: "
    "sph_client.rates.density_diffusion); it keeps the pressure of a free-surface flow "
    "smooth (0: off; scheme 'accurate': 0.1 where the fluid is not confined and gravity "
    "acts, else 0; 'paper': 0; sph_client.free_surface.FreeSurfaceTerms)",
)
SCHEMA["wall_slip"] = (
    "-",
    "no_slip",
    "the dummy-particle walls of the box in the viscous term: 'no_slip' (as no_slip says) "
    "or 'free_slip' (the wall dummies take no part in it: no wall friction, as "
    "TrixiParticles' dam_break_2d with an artificial viscosity; "
    "sph_client.free_surface.FreeSurfaceTerms)",
)


@dataclass
class Wall:
    name: str
    points: list
    closed: bool = False
    velocity: tuple[float, float] = (0.0, 0.0)


@dataclass
class FluidConfig:
    """The validated fluid map (SI units)."""

    dx: float
    lo: tuple[float, float]
    hi: tuple[float, float]
    periodic: tuple[bool, bool]
    rho0: float = 1000.0
    mu: float = 1.0e-3
    h_over_dx: float = 1.5
    c0: float = 1.0
    gravity: tuple[float, float] = (0.0, 0.0)
    p_transport: float = 0.0
    viscosity: str = "morris"
    eta_over_h: float = 0.01
    scheme: str = DEFAULT_SCHEME
    solid_model: str = "force_field"
    wall_model: str = "force_field"
    no_slip: str = "adami"
    traction_correction: bool = True
    midpoint_torque: bool = False
    boxes: list = field(default_factory=list)
    polygons: list = field(default_factory=list)
    exclude: list = field(default_factory=list)
    walls: list = field(default_factory=list)
    wall_gap: float = 0.5
    velocity: dict = field(default_factory=lambda: {"type": "zero"})
    hydrostatic_level: float | None = None
    pack: bool = False
    force_field: dict = field(default_factory=dict)
    dt: float | None = None
    threads: int | None = None
    mpi_imbalance: float = 0.1
    # the viscous step (sph_client.viscous)
    viscosity_solver: str = "explicit"
    viscous_tolerance: float = 1.0e-6
    viscous_max_iter: int = 500
    delta_sph: float = 0.0  # free surfaces (the block after SCHEMA)
    wall_slip: str = "no_slip"  # free surfaces (the block after SCHEMA)

    @property
    def h(self) -> float:
        return self.h_over_dx * self.dx


_checks = FieldChecks(SetupError)
_fail, _choice, _num, _vec, _points = (
    _checks.fail,
    _checks.choice,
    _checks.number,
    _checks.vector,
    _checks.points,
)


#: keys pruned from the fluid map (docs/sph.md, "Schemes"; their last numbers in
#: docs/validation.md) -> what to use instead
PRUNED = {
    "p_background": "the background pressure lost flow rate and lift; the transport velocity "
    "(p_transport, on in the accurate scheme) keeps the particles ordered",
    "density_diffusion": "it was never part of a set that won",
}


def _check_keys(d: Mapping, allowed, where: str):
    gone = sorted(k for k in set(d) & set(PRUNED) if not where)
    if gone:
        raise SetupError(
            f"SETUP fluid key {gone[0]!r} was removed: {PRUNED[gone[0]]} (docs/sph.md, 'Schemes')",
            field=gone[0],
        )
    _checks.known_keys(d, allowed, where, MODEL)


def parse(fluid: Mapping) -> FluidConfig:
    """Validate the fluid map and fill in the defaults."""
    if not isinstance(fluid, Mapping):
        raise SetupError(f"SETUP fluid is {type(fluid).__name__}, expected a map", field="fluid")
    _check_keys(fluid, SCHEMA, "")
    scheme = _choice(fluid, "scheme", tuple(PRESETS))
    preset = PRESETS[scheme]
    user = fluid
    fluid = {**{k: v for k, v in preset.items() if not isinstance(v, tuple)}, **fluid}
    if fluid.get("model") != MODEL:
        _fail("model", fluid.get("model"), f"'{MODEL}'")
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
    cfg = FluidConfig(dx=dx, lo=lo, hi=hi, periodic=(per[0], per[1]))
    cfg.rho0 = _num(fluid, "rho0", 1000.0, positive=True, unit="kg/m^3")
    cfg.mu = _num(fluid, "mu", 1.0e-3, nonneg=True, unit="Pa s")
    cfg.h_over_dx = _num(fluid, "h_over_dx", 1.5, positive=True)
    if not 0.8 <= cfg.h_over_dx <= 3.0:
        _fail("h_over_dx", cfg.h_over_dx, "a number in [0.8, 3]")
    c0 = _num(fluid, "c0", positive=True, unit="m/s")
    vref = _num(fluid, "v_ref", positive=True, unit="m/s")
    if c0 is None and vref is None:
        raise SetupError(
            "SETUP fluid needs 'c0' (m/s) or 'v_ref' (m/s, expected peak speed; c0 = 10 v_ref)",
            field="c0",
        )
    cfg.c0 = c0 if c0 is not None else 10.0 * vref
    cfg.gravity = _vec(fluid, "gravity", [0.0, 0.0], unit="m/s^2")
    cfg.scheme = scheme
    cfg.p_transport = _num(fluid, "p_transport", 0.0, nonneg=True, unit="Pa")
    visc = fluid.get("viscosity", "morris")
    if visc not in ("morris", "monaghan"):
        _fail("viscosity", visc, "'morris' or 'monaghan'")
    cfg.viscosity = visc
    cfg.eta_over_h = _num(fluid, "eta_over_h", 0.01, positive=True)
    for d in range(2):
        if cfg.periodic[d] and hi[d] - lo[d] < 3 * 2 * cfg.h:
            _fail(
                "domain",
                dom,
                f"a periodic length in {'xy'[d]} of at least three kernel "
                f"supports ({6 * cfg.h:.6g} m)",
            )
    _regions(fluid, cfg)
    _walls(fluid, cfg)
    cfg.wall_gap = _num(fluid, "wall_gap", 0.5, positive=True, unit="dx")
    _initial(fluid, cfg)
    ff = fluid.get("force_field", {})
    if not isinstance(ff, Mapping):
        _fail("force_field", ff, "a map {k, t, rc, rc_visc, frac, gauss}")
    _check_keys(ff, ("k", "t", "rc", "rc_visc", "frac", "gauss"), "force_field ")
    out = {}
    for key, unit in (
        ("k", "N/m^2"),
        ("t", "N s/m^3"),
        ("rc", "m"),
        ("rc_visc", "m"),
        ("frac", "-"),
    ):
        v = _num(ff, key, positive=key not in ("k", "t"), nonneg=key in ("k", "t"), unit=unit)
        if v is not None:
            out[key] = v
    if "gauss" in ff:
        g = ff["gauss"]
        if not (isinstance(g, int) and not isinstance(g, bool) and 1 <= g <= 8):
            _fail("force_field.gauss", g, "an integer in [1, 8]")
        out["gauss"] = g
    if "frac" in out and out["frac"] > 1.0:
        _fail("force_field.frac", out["frac"], "a number in (0, 1]")
    cfg.force_field = out
    cfg.solid_model = _choice(fluid, "solid_model", ("force_field", "dummy"))
    cfg.wall_model = _choice(fluid, "wall_model", ("force_field", "dummy", "auto"))
    if cfg.wall_model == "dummy":
        for w in cfg.walls:
            if not on_box_side(w, cfg):
                _fail(
                    "wall_model",
                    "dummy",
                    f"'force_field' or 'auto': wall {w.name!r} does not "
                    "lie on a non-periodic side of the domain box, where the dummy layers go",
                )
    if fluid.get("no_slip") == "morris":
        raise SetupError(
            "SETUP fluid no_slip 'morris' was removed: Morris's no-slip factor did "
            "worse than 'adami' on Table 1 (case 1 lift -35 % against -29 % at "
            "50 per width); use 'mirror' or 'adami' (docs/sph.md, 'Schemes')",
            field="no_slip",
        )
    cfg.no_slip = _choice(fluid, "no_slip", ("adami", "mirror"))
    tc = fluid.get("traction_correction", True)
    if not isinstance(tc, bool):
        _fail("traction_correction", tc, "true or false")
    cfg.traction_correction = tc
    mt = fluid.get("midpoint_torque", False)
    if not isinstance(mt, bool):
        _fail("midpoint_torque", mt, "true or false")
    cfg.midpoint_torque = mt
    tp = preset.get("p_transport")
    if "p_transport" not in user and isinstance(tp, tuple) and tp[0] == TRANSPORT:
        cfg.p_transport = tp[1] * cfg.rho0 * cfg.c0**2 if confined(cfg) else 0.0
    cfg.dt = _num(fluid, "dt", positive=True, unit="s")
    th = fluid.get("threads")
    if th is not None and not (isinstance(th, int) and not isinstance(th, bool) and th >= 1):
        _fail("threads", th, "an integer >= 1")
    cfg.threads = th
    cfg.mpi_imbalance = _num(fluid, "mpi_imbalance", 0.1, positive=True)
    _viscous_step(fluid, cfg)
    _free_surface(fluid, user, preset, cfg)
    return cfg


def _viscous_step(fluid: Mapping, cfg: FluidConfig) -> None:
    """The keys of the viscous step (sph_client.viscous; docs/sph.md, "Viscous step")."""
    cfg.viscosity_solver = _choice(fluid, "viscosity_solver", ("explicit", "implicit"))
    if cfg.viscosity_solver == "implicit" and cfg.viscosity != "morris":
        _fail(
            "viscosity_solver",
            "implicit",
            "'explicit' with viscosity 'monaghan' (the implicit update integrates the Morris term)",
        )
    cfg.viscous_tolerance = _num(fluid, "viscous_tolerance", 1.0e-6, positive=True)
    if cfg.viscous_tolerance >= 1.0:
        _fail("viscous_tolerance", cfg.viscous_tolerance, "a number in (0, 1)")
    mi = fluid.get("viscous_max_iter", 500)
    if not (isinstance(mi, int) and not isinstance(mi, bool) and mi >= 1):
        _fail("viscous_max_iter", mi, "an integer >= 1")
    cfg.viscous_max_iter = mi


def _regions(fluid: Mapping, cfg: FluidConfig) -> None:
    fill = fluid.get("fill")
    if fill is None:
        cfg.boxes = [(cfg.lo, cfg.hi)]
    else:
        if not isinstance(fill, list) or not fill:
            _fail("fill", fill, "a non-empty list of {box: ...} or {polygon: ...}")
        for r in fill:
            if isinstance(r, Mapping) and set(r) == {"box"}:
                b = r["box"]
                if not (isinstance(b, list) and len(b) == 2):
                    _fail("fill.box", b, "[[x0, y0], [x1, y1]] (m)")
                p0, p1 = _points("fill.box", b)
                if not (p1[0] > p0[0] and p1[1] > p0[1]):
                    _fail("fill.box", b, "[[x0, y0], [x1, y1]] with x1 > x0, y1 > y0 (m)")
                cfg.boxes.append((p0, p1))
            elif isinstance(r, Mapping) and set(r) == {"polygon"}:
                cfg.polygons.append(_points("fill.polygon", r["polygon"], 3))
            else:
                _fail("fill", r, "{box: [[x0, y0], [x1, y1]]} or {polygon: [[x, y], ...]}")
    ex = fluid.get("exclude", [])
    if not isinstance(ex, list):
        _fail("exclude", ex, "a list of {polygon: ...} or {circle: ...}")
    for r in ex:
        if isinstance(r, Mapping) and set(r) == {"polygon"}:
            cfg.exclude.append(_points("exclude.polygon", r["polygon"], 3))
        elif isinstance(r, Mapping) and set(r) == {"circle"} and isinstance(r["circle"], Mapping):
            c = r["circle"]
            _check_keys(c, ("center", "radius"), "exclude.circle ")
            ctr = _vec(c, "center", unit="m")
            rad = _num(c, "radius", positive=True, unit="m")
            if ctr is None or rad is None:
                _fail("exclude.circle", c, "{center: [x, y], radius: r} (m)")
            n = 256
            cfg.exclude.append(
                [
                    (
                        ctr[0] + rad * math.cos(2 * math.pi * i / n),
                        ctr[1] + rad * math.sin(2 * math.pi * i / n),
                    )
                    for i in range(n)
                ]
            )
        else:
            _fail("exclude", r, "{polygon: [[x, y], ...]} or {circle: {center, radius}}")


def _walls(fluid: Mapping, cfg: FluidConfig) -> None:
    walls = fluid.get("walls", [])
    if not isinstance(walls, list):
        _fail("walls", walls, "a list of {points: [[x, y], ...], closed, velocity}")
    for i, w in enumerate(walls):
        if not isinstance(w, Mapping):
            _fail("walls", w, "a map {name, points, closed, velocity}")
        _check_keys(w, ("name", "points", "closed", "velocity"), "walls ")
        closed = w.get("closed", False)
        if not isinstance(closed, bool):
            _fail("walls.closed", closed, "true or false")
        pts = _points("walls.points", w.get("points"), 3 if closed else 2)
        vel = _vec(w, "velocity", [0.0, 0.0], unit="m/s")
        cfg.walls.append(Wall(str(w.get("name", f"wall{i}")), pts, closed, vel))


def _initial(fluid: Mapping, cfg: FluidConfig) -> None:
    ini = fluid.get("initial", {})
    if not isinstance(ini, Mapping):
        _fail("initial", ini, "a map {velocity, hydrostatic_level}")
    _check_keys(ini, ("velocity", "hydrostatic_level", "pack"), "initial ")
    pack = ini.get("pack", False)
    if not isinstance(pack, bool):
        _fail("initial.pack", pack, "true or false")
    cfg.pack = pack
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
    cfg.hydrostatic_level = _num(ini, "hydrostatic_level", unit="m")


def _tol(cfg: FluidConfig) -> float:
    return 1e-9 * max(cfg.hi[0] - cfg.lo[0], cfg.hi[1] - cfg.lo[1])


def on_box_side(wall: Wall, cfg: FluidConfig) -> bool:
    """Whether every segment of ``wall`` lies on one non-periodic side of the domain box
    (where ``wall_model: dummy`` can put its layers, outside the box)."""
    pts = list(wall.points) + ([wall.points[0]] if wall.closed else [])
    tol = _tol(cfg)
    for a, b in zip(pts[:-1], pts[1:], strict=True):
        if not any(
            not cfg.periodic[k]
            and any(abs(a[k] - e) <= tol and abs(b[k] - e) <= tol for e in (cfg.lo[k], cfg.hi[k]))
            for k in range(2)
        ):
            return False
    return True


def confined(cfg: FluidConfig) -> bool:
    """Whether the fluid fills its box with no free surface: no ``fill`` regions other than
    the whole box, and every non-periodic side of the box covered by walls. The transport
    velocity of the 'accurate' scheme is on only then: at a free surface its sums push the
    particles outwards (Adami, Hu & Adams 2013 treat free surfaces separately)."""
    if cfg.polygons or cfg.boxes != [(cfg.lo, cfg.hi)]:
        return False
    tol = _tol(cfg)
    for k in range(2):
        if cfg.periodic[k]:
            continue
        j = 1 - k
        for e in (cfg.lo[k], cfg.hi[k]):
            spans = []
            for w in cfg.walls:
                pts = list(w.points) + ([w.points[0]] if w.closed else [])
                for a, b in zip(pts[:-1], pts[1:], strict=True):
                    if abs(a[k] - e) <= tol and abs(b[k] - e) <= tol:
                        spans.append((min(a[j], b[j]), max(a[j], b[j])))
            reach = cfg.lo[j]
            for s0, s1 in sorted(spans):
                if s0 > reach + tol:
                    break
                reach = max(reach, s1)
            if reach < cfg.hi[j] - tol:
                return False
    return True


def _free_surface(fluid: Mapping, user: Mapping, preset: Mapping, cfg: FluidConfig) -> None:
    """The free-surface keys (``delta_sph``), after the rest of the map."""
    ds = preset.get("delta_sph", 0.0)
    if "delta_sph" not in user and isinstance(ds, tuple) and ds[0] == FREE_SURFACE:
        # on for a free surface under gravity (the dam break and the still tank, where it was
        # validated); off without gravity, where it was measured to hurt: Taylor-Couette's
        # torque 0.96 -> 0.89 of the exact value (dummy solids) and 0.82 -> 0.63 (force
        # fields), the injection's fill +1.1 % -> +6 % of the displaced volume
        cfg.delta_sph = ds[1] if not confined(cfg) and any(cfg.gravity) else 0.0
        _wall_slip(fluid, cfg)
        return
    v = _num(fluid, "delta_sph", 0.0, nonneg=True)
    if v > 1.0:
        _fail("delta_sph", v, "a number in [0, 1] (0.1 is the usual value)")
    cfg.delta_sph = v
    _wall_slip(fluid, cfg)


def _wall_slip(fluid: Mapping, cfg: FluidConfig) -> None:
    cfg.wall_slip = _choice(fluid, "wall_slip", ("no_slip", "free_slip"))
