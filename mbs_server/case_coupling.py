"""The case file's ``solver.implicit`` section: the schema (:data:`IMPLICIT`) of the implicit
(strong) coupling's sub-iterations, their stopping rule and acceleration
(:mod:`mbs_server.coupling`; docs/coupling.md)."""

from __future__ import annotations

from .coupling import ACCELERATIONS
from .schema import Key, Map

IMPLICIT = Map(
    {
        "acceleration": Key(
            "str",
            "how the next iterate's forces are found: constant "
            "under-relaxation, Aitken's dynamic relaxation, or "
            "interface quasi-Newton (IQN-ILS)",
            default="iqn-ils",
            choices=ACCELERATIONS,
        ),
        "tol": Key(
            "float",
            "relative interface residual (forces and displacements, "
            "2-norms) below which a step has converged",
            default=1e-4,
            minimum=0,
            exclusive=True,
        ),
        "force_floor": Key(
            "float",
            "the force residual's denominator at least this (N per unit "
            "depth, the 2-norm over the nodes): a body at rest in fluid at "
            "rest feels round-off forces whose relative residual never falls "
            "(0: none)",
            default=0.0,
            minimum=0,
        ),
        "max_iterations": Key(
            "int",
            "sub-iterations per step before on_max_iterations",
            default=50,
            minimum=1,
            maximum=10_000,
        ),
        "on_max_iterations": Key(
            "str",
            "error: stop the run naming the step; warn: accept the "
            "last iterate (one warning line, the count in the summary)",
            default="error",
            choices=("error", "warn"),
        ),
        "relaxation": Key(
            "float",
            "constant: the factor; aitken: the first factor of every "
            "step; iqn-ils: the factor while no column is known",
            default=0.1,
            minimum=0,
            exclusive=True,
            maximum=1,
        ),
        "reuse": Key(
            "int",
            "iqn-ils: converged steps whose columns are kept",
            default=8,
            minimum=0,
            maximum=1000,
        ),
        "filter": Key(
            "float",
            "iqn-ils: QR2 filter, a column whose part orthogonal to "
            "the newer ones is below this fraction of its norm is "
            "dropped",
            default=1e-2,
            minimum=0,
            maximum=1,
        ),
        "fallback": Key(
            "bool",
            "with a worker without 'rollback' (FSIC 1.0, 1.1): run "
            "coupling: linearized instead of refusing to start",
            default=False,
        ),
    },
    "Implicit coupling (solver.coupling: implicit): sub-iterations "
    "per step, their stopping rule and acceleration.",
)
