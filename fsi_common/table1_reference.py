"""The reference values of the paper's Table 1 (cases 1 and 2), held in one place.

Every number the project compares its Table 1 runs against lives here: the converged
reference, the paper's own three columns, the reference's mean flow velocities, the accuracy
targets and the display scales. :mod:`mbs_server.table1`, :mod:`lbm_worker.validation` and
the benchmarks import them; the shipped case files repeat the reference in their
``reference:`` sections, and tests/test_table1.py checks that those copies agree with this
module.

Provenance (docs/physics.md, section 2, "The cases"): the reference is an independent
body-fitted finite element solution (Taylor-Hood P2-P1, steady Navier-Stokes, four meshes,
converged to about 1e-5) of the paper's set-up as this project reads it: a periodic channel
driven by the body force of eq. 15 alone, the cell's centre fixed, case 1 turning
counter-clockwise at +62800 rad/s, no buoyancy term in the force on the cell. Fluent's column
of Table 1 matches it (case 2 to every printed digit, case 1 within 0.25 %). The paper is
Schoergenhumer, Seil, Pirker, Gerstmayr, PARTICLES 2013, Table 1.

Units: 2D forces per unit depth, so fx and fy in N/m and the torque m in N m/m (the paper's
"N" and "N m" are per metre of depth); velocities in m/s.
"""

from __future__ import annotations

#: the quantities of Table 1, in the order of the tuples below: drag, lift, torque
QUANTITIES = ("fx", "fy", "m")

#: units of each quantity (per unit depth)
UNITS = {"fx": "N/m", "fy": "N/m", "m": "N m/m"}

#: converged finite element reference: case -> (fx N/m, fy N/m, m N m/m)
REFERENCE = {1: (2.6068e-3, -7.6378e-4, -12.950e-9), 2: (2.1053e-3, 4.6014e-4, -1.4831e-9)}

#: the paper's Table 1 (Schoergenhumer et al. 2013), same units: source -> case -> values
PAPER = {
    "Fluent": {1: (2.60e-3, -7.62e-4, -12.92e-9), 2: (2.11e-3, 4.60e-4, -1.48e-9)},
    "IB-LB (paper)": {1: (2.64e-3, -7.96e-4, -13.57e-9), 2: (2.13e-3, 4.68e-4, -1.54e-9)},
    "MBD-SPH (paper)": {1: (2.70e-3, -5.40e-4, -12.55e-9), 2: (2.22e-3, 4.32e-4, -1.43e-9)},
}

#: the mean fluid velocity (m/s) of the converged reference: the cell slows the
#: body-force-driven flow below the undisturbed vbar = 0.2 m/s
MEAN_VELOCITY = {1: 0.1344, 2: 0.1590}

#: display scale of each quantity in Table 1 (fx in 1e-3 N, fy in 1e-4 N, m in 1e-9 N m)
SCALE = {"fx": 1e-3, "fy": 1e-4, "m": 1e-9}

#: the project's SPH targets at ~100 particles per width, |relative error| against REFERENCE
#: (docs/physics.md, section 3, "Targets")
TARGET = {"fx": 0.03, "fy": 0.05, "m": 0.03}

#: the key of each quantity in a case file's ``reference:`` section
CASE_KEYS = {"fx": "fx", "fy": "fy", "m": "torque"}
