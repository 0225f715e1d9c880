# Case 4 without artificial damping, strongly coupled (issue 19; docs/coupling.md): the same
# as paper_case4_deformable_cell.yaml, but the cell is purely elastic (damping 0) and every
# coupling step is sub-iterated to the interface's fixed point (solver.coupling: implicit,
# IQN-ILS; the worker needs FSIC 1.2's 'rollback': sph-worker and lbm-worker have it). About
# 3 sub-iterations per step (docs/validation.md, "Case 4 without damping"), and the worker's
# fluid part no longer overlaps the server's step: some 4 times the wall time per step of the
# linearized scheme.
#
# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Fig. 3, case 4: case 3 with a
# deformable cell. The free, neutrally buoyant cell (rho_s = rho0 = 1000 kg/m^3, diameter
# d = 8e-6 m) is a plane-stress disc (the paper's "linear plate"), E = 33000 Pa, nu = 0.45,
# thickness 1 m (per unit depth, like every 2D force here), Saint Venant-Kirchhoff, Q9
# elements on an O-grid (docs/flexible.md). It starts undeformed at (42.5e-6, 6e-6) m with
# the local Poiseuille velocity in x, in the channel driven by eq. 15 with vbar = 2/3 m/s
# (the paper's "Re = 50" is on the peak speed; Re = 33 on vbar and b: docs/physics.md,
# section 2).
# The body force acts on the cell too (gravity below). Measured: y(t) of the centroid,
# rotation and shear deformation for t in [0, 1.5e-3] s:
#   python -m mbs_server.measures results/paper_case4.h5
name: paper_case4_implicit
description: Fig. 3 case 4 without damping, implicit coupling (IQN-ILS)
time:
  end: 1.5e-3           # s
  dt: auto
gravity: [3200.0, 0.0]  # m/s^2, the same body force as the fluid's (neutral buoyancy)
bodies:
  - type: plane_stress
    name: cell
    # 6 divisions: 108 Q9 elements, 457 nodes (914 coordinates), 48 surface nodes 5.2e-7 m
    # apart (~dx at 100 per width). 8 divisions: 192 elements, 801 nodes, 64 surface nodes
    # (as the rigid cell of case 3), about 1.6 times the cost per step (docs/flexible.md)
    mesh: {type: disc, centre: [42.5e-6, 6.0e-6], radius: 4.0e-6, divisions: 6}
    element: q9
    E: 33000.0          # Pa
    nu: 0.45
    thickness: 1.0      # m (per unit depth)
    density: 1000.0     # kg/m^3
    # local Poiseuille speed u(y) = 6 vbar y (b - y) / b^2 at y = 6e-6 m
    velocity: [0.4224, 0.0]
    # no Kelvin-Voigt damping: the added-mass instability of the partitioned scheme is gone
    # with implicit coupling (paper_case4_deformable_cell.yaml needs 1e-7 s with linearized)
    damping: 0.0        # s
solver:
  coupling: implicit
  implicit:
    acceleration: iqn-ils
    tol: 1.0e-4         # relative interface residual (forces and displacements)
    max_iterations: 50
  # Newton's relative residual: positions of ~1e-4 m stored to 1e-20 m make strains of
  # ~1e-13 on elements of 5e-7 m, i.e. a residual floor of ~1e-9 of the forces on the cell;
  # the default 1e-10 is below it (docs/flexible.md)
  rtol: 1.0e-8
fluid:
  model: sph
  # Boundary model: the paper's force fields (eq. 7-8), to reproduce its results. The
  # accurate default (docs/sph.md, "Schemes"; Table 1 side by side in docs/validation.md):
  # delete this line, or run
  #   mbs-server run cases/paper_case4_deformable_cell.yaml --scheme accurate
  scheme: paper
  # Resolution knob: particles per channel width = b / dx = 50e-6 / dx.
  # 5.0e-7 -> 100 per width (the paper's resolution); 1.0e-6 -> 50; 2.0e-6 -> 25.
  dx: 5.0e-7            # m
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  v_ref: 1.0            # m/s, expected peak speed (c0 = 10 v_ref)
  gravity: [3200.0, 0.0]   # m/s^2, eq. 15: g = 12 nu vbar / b^2 with vbar = 0.6667 m/s
  domain: {lo: [0.0, 0.0], hi: [250.0e-6, 50.0e-6], periodic: [true, false]}
  walls:
    - {name: bottom, points: [[0.0, 0.0], [250.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 50.0e-6], [250.0e-6, 50.0e-6]]}
  initial:
    velocity: {type: poiseuille, umax: 1.0, y0: 0.0, y1: 50.0e-6}   # m/s, 1.5 vbar
output:
  every: 10
  snapshot_interval: 2.5e-4
