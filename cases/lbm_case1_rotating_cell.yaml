# Immersed-boundary lattice Boltzmann version of cases/paper_case1_rotating_cell.yaml: the same
# bodies, constraints and time; only the fluid block differs (model: lbm, docs/lbm.md).
# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Table 1, case 1 (see
# docs/physics.md, section 2): a rigid cell of diameter 8e-6 m, centre held at
# (75e-6, 25e-6) m, turning counter-clockwise at 62800 rad/s in a periodic channel
# 250e-6 x 50e-6 m driven by the body force of eq. 15 (vbar = 0.2 m/s, Re = 10). Measured:
# the steady drag fx, lift fy and torque m (per unit depth). Converged reference: the
# `reference:` section of cases/paper_case1_rotating_cell.yaml (fsi_common/table1_reference.py).
name: lbm_case1
description: Table 1 case 1, rotating fixed cell, Re = 10
time:
  end: 2.0e-3           # s (0.8 viscous times b^2/nu: steady, see the force history)
  dt: auto              # the SPH worker's stable step
bodies:
  - type: rigid
    name: cell
    density: 1000.0     # kg/m^3 (mass and inertia of a uniform disc)
    position: [75.0e-6, 25.0e-6]
    omega: 62800.0      # rad/s
    surface: {type: circle, radius: 4.0e-6, nodes: 64}
constraints:
  - {type: lock, body: cell, coordinate: x}
  - {type: lock, body: cell, coordinate: y}
  - {type: prescribed, body: cell, coordinate: theta, motion: {rate: 62800.0}}
solver: {coupling: linearized}
fluid:
  model: lbm
  # Resolution knob: lattice cells per channel width = b / dx = 50e-6 / dx.
  # 5.0e-7 -> 100 per width (the paper's resolution); 1.0e-6 -> 50; 2.0e-6 -> 25.
  dx: 5.0e-7            # m
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  tau: 1.0              # BGK relaxation time: LB step (tau - 1/2) dx^2 / (3 nu) = 4.17e-8 s at dx 5e-7
  v_ref: 0.3            # m/s, expected peak speed (SETUP refuses a lattice Mach number > 0.3)
  gravity: [960.0, 0.0]   # m/s^2, eq. 15: g = 12 nu vbar / b^2 with vbar = 0.2 m/s
  domain: {lo: [0.0, 0.0], hi: [250.0e-6, 50.0e-6], periodic: [true, false]}
  walls:                # the no-slip sides of the lattice (half-way bounce-back)
    - {name: bottom, points: [[0.0, 0.0], [250.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 50.0e-6], [250.0e-6, 50.0e-6]]}
output:
  every: 10
  snapshot_interval: 2.5e-4
