# Immersed-boundary lattice Boltzmann version of cases/paper_case3_free_cell.yaml: the same
# bodies, constraints and time; only the fluid block differs (model: lbm, docs/lbm.md).
# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Fig. 3, case 3: a free, neutrally
# buoyant rigid cell (rho_s = rho0) starting at (42.5e-6, 6e-6) m with the local Poiseuille
# velocity in x, in the channel driven by eq. 15 with vbar = 2/3 m/s. The paper calls this
# "Re = 50"; on vbar and b it is Re = 33 (50 on the peak speed 1 m/s): docs/physics.md,
# section 2.
# The body force acts on the cell too (gravity below). Measured: y(t) for t in [0, 1.5e-3] s,
# migrating to a lateral equilibrium between wall and centre line (Segre-Silberberg).
name: lbm_case3
description: Fig. 3 case 3, free rigid cell, vbar = 2/3 m/s
time:
  end: 1.5e-3           # s
  dt: auto
gravity: [3200.0, 0.0]  # m/s^2, the same body force as the fluid's (neutral buoyancy)
bodies:
  - type: rigid
    name: cell
    density: 1000.0
    position: [42.5e-6, 6.0e-6]
    # local Poiseuille speed u(y) = 6 vbar y (b - y) / b^2 at y = 6e-6 m
    velocity: [0.4224, 0.0]
    surface: {type: circle, radius: 4.0e-6, nodes: 64}
solver: {coupling: linearized}
fluid:
  model: lbm
  # Resolution knob: lattice cells per channel width = b / dx = 50e-6 / dx.
  # 5.0e-7 -> 100 per width (the paper's resolution); 1.0e-6 -> 50; 2.0e-6 -> 25.
  dx: 5.0e-7            # m
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  tau: 1.0              # BGK relaxation time: LB step (tau - 1/2) dx^2 / (3 nu) = 4.17e-8 s at dx 5e-7
  v_ref: 1.0            # m/s, expected peak speed (SETUP refuses a lattice Mach number > 0.3)
  gravity: [3200.0, 0.0]   # m/s^2, eq. 15: g = 12 nu vbar / b^2 with vbar = 0.6667 m/s
  domain: {lo: [0.0, 0.0], hi: [250.0e-6, 50.0e-6], periodic: [true, false]}
  walls:                # the no-slip sides of the lattice (half-way bounce-back)
    - {name: bottom, points: [[0.0, 0.0], [250.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 50.0e-6], [250.0e-6, 50.0e-6]]}
  initial:
    velocity: {type: poiseuille, umax: 1.0, y0: 0.0, y1: 50.0e-6}   # m/s, 1.5 vbar
output:
  every: 10
  snapshot_interval: 2.5e-4
