"""The case file's schema: every field with its unit, default and allowed values (:data:`CASE`),
and the limits that bound what a case may ask for (:data:`MAX_NODES`, :data:`MAX_STEPS`, ...).

:mod:`mbs_server.case` validates a case against it and writes docs/case-schema.md from it.
"""

from __future__ import annotations

from .ancf import INTEGRATION
from .case_coupling import IMPLICIT
from .case_yaml import (
    ALIAS_FLOOR_NODES,
    MAX_ALIAS_EXPANSION,
    MAX_ALIASES,
    MAX_FILE_BYTES,
    MAX_YAML_NODES,
    g3,
)
from .contact_case import CONTACT
from .schema import Key, ListOf, Map, OneOf

COORDS = ("x", "y", "theta")

# Limits: generous for real work, they keep a typing error (an extra 0, a wrong exponent) from
# becoming an absurd allocation or a run that cannot end. Each is a named error at validate.
#: surface nodes of the whole case (the fluid's interface; a circle's ``nodes``, a polyline's
#: points, a beam's segments, a mesh's boundary)
MAX_NODES = 1_000_000
#: elements of one flexible body (an ANCF beam's ``elements``, a plane-stress mesh's)
MAX_ELEMENTS = 100_000
#: coupling steps of a run (time.end / time.dt); the driver checks the same bound when
#: time.dt is 'auto'
MAX_STEPS = 1_000_000_000
#: worker steps per coupling step
MAX_SUBSTEPS = 10_000
#: entries of the bodies, and of the constraints and forces, lists
MAX_BODIES = 10_000
MAX_ITEMS = 100_000
_surface = OneOf(
    {
        "circle": Map(
            {
                "radius": Key("float", "radius of the circle", "m", minimum=0, exclusive=True),
                "nodes": Key(
                    "int",
                    "number of surface nodes (segments)",
                    default=64,
                    minimum=3,
                    maximum=MAX_NODES,
                ),
            },
            "A circle about the body's reference point, nodes counter-clockwise from angle 0.",
        ),
        "polyline": Map(
            {
                "points": Key(
                    "points", "node coordinates in the body frame", "m", max_items=MAX_NODES
                ),
                "closed": Key("bool", "join the last node to the first", default=True),
            },
            "Nodes given explicitly, in the body frame (relative to the centre of mass).",
        ),
    }
)

BEAM_ENDS = ("free", "clamped", "pinned")

_beam_surface = OneOf(
    {
        "centreline": Map(
            {
                "per_element": Key(
                    "int", "surface segments per element", default=4, minimum=1, maximum=MAX_NODES
                ),
            },
            "An open polyline on the centre line (the fluid sees a line; its force-field range "
            "gives it a thickness of about the interaction radius).",
        ),
        "faces": Map(
            {
                "thickness": Key(
                    "float",
                    "distance h between the two faces (at y = +-h/2)",
                    "m",
                    minimum=0,
                    exclusive=True,
                ),
                "per_element": Key(
                    "int",
                    "segments per element on each face",
                    default=4,
                    minimum=1,
                    maximum=MAX_NODES,
                ),
            },
            "A closed outline: both faces, counter-clockwise, with straight end caps.",
        ),
    }
)

_mesh = OneOf(
    {
        "disc": Map(
            {
                "centre": Key("vector", "centre of the disc", "m"),
                "radius": Key("float", "radius", "m", minimum=0, exclusive=True),
                "divisions": Key(
                    "int",
                    "elements per side of the O-grid's inner square (3 n^2 "
                    "elements; 8 n boundary nodes with q9, 4 n with q4)",
                    default=4,
                    minimum=1,
                    maximum=MAX_ELEMENTS,
                ),
                "layers": Key(
                    "int",
                    "radial element layers outside the square (default n/2)",
                    default=None,
                    minimum=1,
                    maximum=MAX_ELEMENTS,
                ),
            },
            "An O-grid disc: a central square and four mapped blocks out to the circle.",
        ),
        "rectangle": Map(
            {
                "origin": Key("vector", "lower-left corner", "m"),
                "size": Key("vector", "[Lx, Ly]", "m"),
                "nx": Key("int", "elements along x", minimum=1, maximum=MAX_ELEMENTS),
                "ny": Key("int", "elements along y", minimum=1, maximum=MAX_ELEMENTS),
            },
            "A structured rectangle; edges named left, right, bottom, top.",
        ),
    }
)

_body = OneOf(
    {
        "rigid": Map(
            {
                "name": Key("str", "unique body name"),
                "mass": Key(
                    "float",
                    "mass per unit depth; omit to compute from density and a circle surface",
                    "kg/m",
                    default=None,
                    minimum=0,
                    exclusive=True,
                ),
                "inertia": Key(
                    "float",
                    "moment of inertia about the centre of mass per unit depth; "
                    "omit to compute from density and a circle surface",
                    "kg m^2/m",
                    default=None,
                    minimum=0,
                    exclusive=True,
                ),
                "density": Key(
                    "float",
                    "density, used with a circle surface when mass/inertia are "
                    "omitted (a uniform disc)",
                    "kg/m^3",
                    default=None,
                    minimum=0,
                    exclusive=True,
                ),
                "position": Key("vector", "initial centre of mass", "m"),
                "angle": Key("float", "initial angle theta, counter-clockwise", "rad", default=0.0),
                "velocity": Key(
                    "vector", "initial velocity of the centre of mass", "m/s", default=[0.0, 0.0]
                ),
                "omega": Key("float", "initial angular velocity (+z)", "rad/s", default=0.0),
                "surface": Key(
                    _surface, "FSI surface of the body (none: no fluid forces)", default=None
                ),
            },
            "A planar rigid body with coordinates (x, y, theta) of its centre of mass.",
        ),
        "ancf_beam": Map(
            {
                "name": Key("str", "unique body name"),
                "start": Key("vector", "reference position of the first end", "m"),
                "end": Key(
                    "vector", "reference position of the second end (straight reference line)", "m"
                ),
                "elements": Key(
                    "int", "number of ANCF elements", default=8, minimum=1, maximum=MAX_ELEMENTS
                ),
                "E": Key("float", "Young's modulus", "Pa", minimum=0, exclusive=True),
                "A": Key(
                    "float",
                    "cross-section area (2D FSI: per unit depth, = thickness h)",
                    "m^2",
                    minimum=0,
                    exclusive=True,
                ),
                "I": Key(
                    "float",
                    "second moment of area (2D FSI: per unit depth, = h^3/12)",
                    "m^4",
                    minimum=0,
                    exclusive=True,
                ),
                "density": Key(
                    "float", "density (mass per length rho A)", "kg/m^3", minimum=0, exclusive=True
                ),
                "integration": Key(
                    "str",
                    "Gauss points per element, axial / bending: full = 5 / 3 "
                    "(Exudyn's default), reduced-4-2 = 4 / 2 (Exudyn's reduced order), "
                    "reduced-3-2 = 3 / 2 (this code's former 'reduced', a name now refused "
                    "as ambiguous)",
                    default="full",
                    choices=tuple(INTEGRATION),
                ),
                "velocity": Key("vector", "initial uniform velocity", "m/s", default=[0.0, 0.0]),
                "boundary": Key(
                    Map(
                        {
                            "start": Key(
                                "str",
                                "condition at the first end",
                                default="free",
                                choices=BEAM_ENDS,
                            ),
                            "end": Key(
                                "str",
                                "condition at the second end",
                                default="free",
                                choices=BEAM_ENDS,
                            ),
                        },
                        "clamped: position and slope direction held (3 equations); pinned: "
                        "position held (2 equations); free.",
                    ),
                    "end conditions",
                    default={},
                ),
                "tip_load": Key(
                    "vector",
                    "dead force at the second end (2D: per unit depth)",
                    "N or N/m",
                    default=[0.0, 0.0],
                ),
                "distributed_load": Key(
                    "vector",
                    "dead load per reference length (2D: per depth)",
                    "N/m or N/m^2",
                    default=[0.0, 0.0],
                ),
                "surface": Key(
                    _beam_surface, "FSI surface of the beam (none: no fluid forces)", default=None
                ),
            },
            "A flexible 2D ANCF beam (Gerstmayr & Irschik 2008; docs/flexible.md): 4 coordinates "
            "per node (position and slope), n elements, one body.",
        ),
        "plane_stress": Map(
            {
                "name": Key("str", "unique body name"),
                "mesh": Key(_mesh, "the reference configuration"),
                "element": Key(
                    "str",
                    "quadrilateral: q4 (bilinear) or q9 (biquadratic, no shear locking)",
                    default="q9",
                    choices=("q4", "q9"),
                ),
                "E": Key("float", "Young's modulus", "Pa", minimum=0, exclusive=True),
                "nu": Key(
                    "float", "Poisson's ratio (< 0.5)", minimum=-1, exclusive=True, maximum=0.4999
                ),
                "thickness": Key(
                    "float",
                    "thickness (2D FSI: 1 m, per unit depth)",
                    "m",
                    default=1.0,
                    minimum=0,
                    exclusive=True,
                ),
                "density": Key("float", "density", "kg/m^3", minimum=0, exclusive=True),
                "velocity": Key(
                    "vector", "initial velocity of the centroid", "m/s", default=[0.0, 0.0]
                ),
                "omega": Key(
                    "float",
                    "initial rigid angular velocity about the centroid (+z)",
                    "rad/s",
                    default=0.0,
                ),
                "damping": Key(
                    "float",
                    "Kelvin-Voigt retardation time beta: S = C (E + beta dE/dt), "
                    "objective material damping, mode k damped by zeta = beta omega_k / 2 "
                    "(0: elastic; docs/flexible.md)",
                    "s",
                    default=0.0,
                    minimum=0,
                ),
                "clamped": Key(
                    ListOf("str"),
                    "rectangle edges held at their reference positions (left, right, bottom, top)",
                    default=[],
                ),
                "surface": Key(
                    "bool",
                    "FSI surface on the outer boundary nodes (counter-clockwise)",
                    default=True,
                ),
            },
            "A plane-stress continuum body (the paper's 'linear plate'): total Lagrangian, Saint "
            "Venant-Kirchhoff, coordinates = current node positions (docs/flexible.md).",
        ),
    }
)
FLEXIBLE = ("ancf_beam", "plane_stress")

_motion = Map(
    {
        "value": Key(
            "float", "value at t = 0 (default: the initial coordinate)", "m or rad", default=None
        ),
        "rate": Key("float", "constant rate", "m/s or rad/s", default=0.0),
        "amplitude": Key("float", "harmonic amplitude", "m or rad", default=0.0),
        "omega": Key("float", "harmonic angular frequency", "rad/s", default=0.0),
        "phase": Key("float", "harmonic phase", "rad", default=0.0),
    },
    "f(t) = value + rate t + amplitude sin(omega t + phase).",
)

_constraint = OneOf(
    {
        "fixed": Map(
            {
                "body": Key("str", "body whose point is held"),
                "point": Key("vector", "the point, in the body frame", "m", default=[0.0, 0.0]),
            },
            "Holds a point of a body at its initial world position (2 equations).",
        ),
        "revolute": Map(
            {
                "body": Key("str", "first body"),
                "other": Key("str", "second body, or 'ground'", default="ground"),
                "point": Key("vector", "joint position in the world frame at t = 0", "m"),
            },
            "A pin joint at a world point (2 equations).",
        ),
        "prismatic": Map(
            {
                "body": Key("str", "the sliding body"),
                "other": Key("str", "the guiding body, or 'ground'", default="ground"),
                "axis": Key("vector", "sliding direction (world frame at t = 0)", "-"),
            },
            "The body slides along an axis through its centre; rotation relative to 'other' is "
            "locked (2 equations).",
        ),
        "lock": Map(
            {
                "body": Key("str", "body"),
                "coordinate": Key("str", "which coordinate", choices=COORDS),
            },
            "Keeps one coordinate at its initial value (1 equation).",
        ),
        "prescribed": Map(
            {
                "body": Key("str", "body"),
                "coordinate": Key("str", "which coordinate", choices=COORDS),
                "motion": Key(_motion, "the time function"),
            },
            "Drives one coordinate: q = f(t), e.g. theta = omega t or a piston stroke x(t).",
        ),
    }
)

_force = OneOf(
    {
        "spring": Map(
            {
                "body": Key("str", "first body"),
                "point": Key("vector", "attachment in the first body's frame", "m", default=[0, 0]),
                "other": Key("str", "second body, or 'ground'", default="ground"),
                "other_point": Key(
                    "vector",
                    "attachment: in the second body's frame, or world point for ground",
                    "m",
                ),
                "stiffness": Key("float", "k per unit depth", "N/m^2", minimum=0),
                "damping": Key("float", "c per unit depth", "N s/m^2", default=0.0, minimum=0),
                "rest_length": Key(
                    "float", "L0 (default: initial distance)", "m", default=None, minimum=0
                ),
            },
            "Linear spring-damper along the line of its two attachment points.",
        ),
        "load": Map(
            {
                "body": Key("str", "body"),
                "force": Key(
                    "vector",
                    "constant force at the centre of mass, per unit depth",
                    "N/m",
                    default=[0.0, 0.0],
                ),
                "torque": Key("float", "constant torque per unit depth", "N m/m", default=0.0),
            },
            "A constant external load.",
        ),
    }
)

CASE = Map(
    {
        "name": Key("str", "case name (used in outputs)"),
        "description": Key("str", "free text", default=""),
        "time": Key(
            Map(
                {
                    "end": Key("float", "end time", "s", minimum=0, exclusive=True),
                    "dt": Key(
                        "float_or_auto",
                        "coupling step; 'auto': the worker's step (READY.dt). A dt that does "
                        "not divide end is shortened to end/ceil(end/dt), so that the run ends "
                        "on end; with 'auto' the run ends at the first multiple of the worker's "
                        "step at or after end",
                        "s",
                        default="auto",
                        minimum=0,
                        exclusive=True,
                    ),
                    "substeps": Key(
                        "int",
                        "worker steps per coupling step (needs worker sub-cycling)",
                        default=1,
                        minimum=1,
                        maximum=MAX_SUBSTEPS,
                    ),
                },
                f"Time span and coupling step: time.end / time.dt at most {g3(MAX_STEPS)} steps.",
            )
        ),
        "gravity": Key(
            "vector", "gravitational acceleration acting on the bodies", "m/s^2", default=[0.0, 0.0]
        ),
        "bodies": Key(ListOf(_body, min_items=1, max_items=MAX_BODIES), "the bodies"),
        "constraints": Key(
            ListOf(_constraint, max_items=MAX_ITEMS), "joints and prescribed motions", default=[]
        ),
        "forces": Key(ListOf(_force, max_items=MAX_ITEMS), "springs and loads", default=[]),
        "contact": Key(
            CONTACT, "mechanical contact (none: bodies pass through each other)", default=None
        ),
        "solver": Key(
            Map(
                {
                    "rho_inf": Key(
                        "float",
                        "spectral radius at infinity of generalized-alpha",
                        default=0.9,
                        minimum=0,
                        maximum=1,
                    ),
                    "formulation": Key(
                        "str",
                        "constraint formulation",
                        default="index3",
                        choices=("index3", "index2-stabilized"),
                    ),
                    "rtol": Key(
                        "float",
                        "Newton tolerance on the relative residual",
                        default=1e-10,
                        minimum=0,
                        exclusive=True,
                    ),
                    "ctol": Key(
                        "float",
                        "Newton tolerance on the constraints",
                        "m or rad",
                        default=1e-13,
                        minimum=0,
                        exclusive=True,
                    ),
                    "max_iter": Key("int", "Newton iterations per step", default=25, minimum=1),
                    "matrix_reuse": Key(
                        "bool",
                        "Newton starts each step with the last factorised iteration "
                        "matrix (chord iterations: back-substitutions only) while each "
                        "cuts the residual 4x, else full Newton; the same tolerance "
                        "(systems solved by SuperLU: plane stress; docs/mbs.md)",
                        default=True,
                    ),
                    "coupling": Key(
                        "str",
                        "explicit: forces of the last step held fixed (the paper's "
                        "weak coupling); linearized: plus the worker's d f/d v in the "
                        "implicit step; implicit: sub-iterations of every step until the "
                        "interface residual is below solver.implicit.tol (needs a worker "
                        "with 'rollback', FSIC 1.2; docs/coupling.md)",
                        default="linearized",
                        choices=("explicit", "linearized", "implicit"),
                    ),
                    "implicit": Key(IMPLICIT, default={}),
                },
                "Structural integrator and coupling scheme.",
            ),
            default={},
        ),
        "fluid": Key(
            "map",
            "the fluid, sent to the worker as SETUP.fluid; `model` names the "
            "fluid model (sph, lbm, mock-drag, ...): the keys of each installed model are "
            "below, checked before anything starts",
        ),
        "output": Key(
            Map(
                {
                    "file": Key(
                        "str",
                        "HDF5 results file (relative to the case file's folder, or "
                        "absolute); default results/<name>.h5",
                        default=None,
                    ),
                    "every": Key("int", "record every n-th step", default=1, minimum=1),
                    "flush_every": Key(
                        "int",
                        "write to disk every n records (a crash loses at most these)",
                        default=100,
                        minimum=1,
                    ),
                    "snapshot_interval": Key(
                        "float", "fluid field snapshots (0: none)", "s", default=0.0, minimum=0
                    ),
                    "checkpoint_interval": Key(
                        "float", "checkpoints of the worker (0: none)", "s", default=0.0, minimum=0
                    ),
                },
                "What is written, and how often.",
            ),
            default={},
        ),
        "reference": Key(
            Map(
                {
                    "source": Key(
                        "str", "where the values come from (a publication, a converged run)"
                    ),
                    "body": Key("str", "the body they belong to (a body name)"),
                    "fx": Key(
                        "float",
                        "fluid force on the body in x (as bodies/<name>/fsi_force)",
                        "N/m",
                        default=None,
                    ),
                    "fy": Key("float", "fluid force on the body in y", "N/m", default=None),
                    "torque": Key(
                        "float",
                        "fluid torque on the body (as bodies/<name>/fsi_torque)",
                        "N m/m",
                        default=None,
                    ),
                },
                "A published or converged reference for the run's result, for the comparison table "
                "of `mbs-server plot`: any of fx, fy, torque, at least one.",
            ),
            "reference values of the result (none: no comparison)",
            default=None,
        ),
    }
)
CASE.doc = (
    "A case file is YAML. Every quantity is SI; in 2D, masses, forces and inertias are per unit "
    "depth. Unknown keys are errors. Validated before anything starts.\n\n"
    "Numbers are read as in YAML 1.2: `5e-2`, `1e3` and `1.0e5` are floats (YAML 1.1, and so "
    "PyYAML's safe_load, reads a float without a dot or without an exponent sign as text); a "
    "number beyond the largest double (`1e400`) is an error, not infinity.\n\n"
    f"Limits (each a named error): {MAX_NODES} surface nodes in all; {MAX_ELEMENTS} elements "
    f"per flexible body; {g3(MAX_STEPS)} coupling steps (time.end / time.dt, checked again "
    f"when time.dt is 'auto'); {MAX_BODIES} bodies, {MAX_ITEMS} constraints and as many "
    f"forces; a case file of {MAX_FILE_BYTES >> 20} MiB (UTF-8) with {MAX_ALIASES} YAML "
    f"aliases, expanding to at most {MAX_YAML_NODES} YAML nodes, and by aliases to more than "
    f"{ALIAS_FLOOR_NODES} nodes only up to {MAX_ALIAS_EXPANSION} times the nodes written."
)
