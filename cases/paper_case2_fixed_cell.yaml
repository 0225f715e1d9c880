# Schörgenhumer et al., PARTICLES 2013, section 3.1 and Table 1, case 2: the cell's centre
# held at (75e-6, 12.5e-6) m, rotation locked, vbar = 0.2 m/s (Re = 10). Converged reference:
# the `reference:` section below (fsi_common/table1_reference.py; docs/physics.md, section 2).
name: paper_case2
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
  model: sph
  # Boundary model: the paper's force fields (eq. 7-8), to reproduce its results. The
  # accurate default (docs/sph.md, "Schemes"; Table 1 side by side in docs/validation.md):
  # delete this line, or run
  #   mbs-server run cases/paper_case2_fixed_cell.yaml --scheme accurate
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
  source: converged finite elements (docs/validation.md, Table 1 case 2)
  body: cell
  fx: 2.1053e-3         # N/m
  fy: 4.6014e-4        # N/m
  torque: -1.4831e-9    # N m/m
output:
  every: 10
  snapshot_interval: 2.5e-4
