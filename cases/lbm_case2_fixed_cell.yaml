# Immersed-boundary lattice Boltzmann version of cases/paper_case2_fixed_cell.yaml: the same
# bodies, constraints and time; only the fluid block differs (model: lbm, docs/lbm.md).
# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Table 1, case 2: the cell's centre
# held at (75e-6, 12.5e-6) m, rotation locked, vbar = 0.2 m/s (Re = 10). Converged reference
# (docs/physics.md, section 2): the `reference:` section of cases/paper_case2_fixed_cell.yaml.
name: lbm_case2
description: Table 1 case 2, fixed cell off the centre line, Re = 10
time:
  end: 2.0e-3           # s
  dt: auto
bodies:
  - type: rigid
    name: cell
    density: 1000.0
    position: [75.0e-6, 12.5e-6]
    surface: {type: circle, radius: 4.0e-6, nodes: 64}
constraints:
  - {type: lock, body: cell, coordinate: x}
  - {type: lock, body: cell, coordinate: y}
  - {type: lock, body: cell, coordinate: theta}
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
