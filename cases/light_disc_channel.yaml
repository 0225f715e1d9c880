# A light rigid disc pushed through a channel of fluid at rest (issue 19: the added-mass
# check of implicit coupling). Disc radius 8e-6 m in a 50e-6 m wide periodic channel, density
# rho_s = 0.1 rho_f (here 100 kg/m^3; 10 kg/m^3 for the ratio 0.01), a constant load along x
# from t = 0. The fluid's added mass (about rho_f pi r^2, more in the channel) is 10 (100)
# times the disc's own: the weak (explicit or linearized) scheme diverges within a few steps,
# implicit coupling does not (docs/coupling.md; tests/test_implicit_coupling.py, benchmarks/
# implicit_coupling.py). LBM at 25 cells per width: a coarse, fast fluid.
name: light_disc_channel
description: light disc (rho_s / rho_f = 0.1) pushed through fluid at rest, implicit coupling
time:
  end: 1.0e-4           # s
  dt: auto              # the LB step pair (READY.dt)
bodies:
  - type: rigid
    name: disc
    density: 100.0      # kg/m^3 (rho_s / rho_f = 0.1)
    position: [50.0e-6, 25.0e-6]
    surface: {type: circle, radius: 8.0e-6, nodes: 48}
constraints:
  - {type: lock, body: disc, coordinate: y}
  - {type: lock, body: disc, coordinate: theta}
forces:
  - {type: load, body: disc, force: [2.0e-4, 0.0]}   # N/m
solver:
  coupling: implicit
  implicit:
    acceleration: iqn-ils
    tol: 1.0e-5
    max_iterations: 50
fluid:
  model: lbm
  dx: 2.0e-6            # m: 25 cells per width
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  tau: 1.0
  v_ref: 0.5            # m/s
  domain: {lo: [0.0, 0.0], hi: [100.0e-6, 50.0e-6], periodic: [true, false]}
  walls:
    - {name: bottom, points: [[0.0, 0.0], [100.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 50.0e-6], [100.0e-6, 50.0e-6]]}
output:
  every: 1
