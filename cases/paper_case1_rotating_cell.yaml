# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Table 1, case 1 (see
# docs/physics.md, section 2): a rigid cell of diameter 8e-6 m, centre held at
# (75e-6, 25e-6) m, turning counter-clockwise at 62800 rad/s in a periodic channel
# 250e-6 x 50e-6 m driven by the body force of eq. 15 (vbar = 0.2 m/s, Re = 10). Measured:
# the steady drag fx, lift fy and torque m (per unit depth), against the converged reference
# in the `reference:` section below (fsi_common/table1_reference.py; docs/physics.md, section 2).
name: paper_case1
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
  model: sph
  # Boundary model: the paper's force fields (eq. 7-8), to reproduce its results. The
  # accurate default (docs/sph.md, "Schemes"; Table 1 side by side in docs/validation.md):
  # delete this line, or run
  #   mbs-server run cases/paper_case1_rotating_cell.yaml --scheme accurate
  scheme: paper
  # Resolution knob: particles per channel width = b / dx = 50e-6 / dx.
  # 5.0e-7 -> 100 per width (the paper's resolution); 1.0e-6 -> 50; 2.0e-6 -> 25.
  dx: 5.0e-7            # m
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  v_ref: 0.3          # m/s, expected peak speed (c0 = 10 v_ref)
  gravity: [960.0, 0.0]   # m/s^2, eq. 15: g = 12 nu vbar / b^2 with vbar = 0.2 m/s
  domain: {lo: [0.0, 0.0], hi: [250.0e-6, 50.0e-6], periodic: [true, false]}
  walls:
    - {name: bottom, points: [[0.0, 0.0], [250.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 50.0e-6], [250.0e-6, 50.0e-6]]}
reference:   # printed against the run's steady values at its end
  source: converged finite elements (docs/validation.md, Table 1 case 1)
  body: cell
  fx: 2.6068e-3         # N/m
  fy: -7.6378e-4        # N/m
  torque: -12.950e-9    # N m/m
output:
  every: 10
  snapshot_interval: 2.5e-4
