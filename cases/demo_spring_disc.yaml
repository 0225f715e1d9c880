# Demo: a disc on a spring in a uniform stream, linear drag fluid (runs in seconds).
#
# The disc (mass m per depth) is tied to the ground by a spring (k) and pulled by the fluid:
# f = c P (U - v), P the perimeter of its surface polygon. Exactly:
#   m x'' + c P x' + k x = c P U_x      (damped oscillator, equilibrium x = c P U_x / k)
# tests/test_mbs_coupled.py compares the coupled run with that solution.
name: demo_spring_disc
description: disc on a spring in a uniform linear-drag stream (analytic mock fluid)
time:
  end: 0.5          # s
  dt: 1.0e-3        # s, coupling step
bodies:
  - type: rigid
    name: disc
    mass: 0.05          # kg/m
    inertia: 2.5e-6     # kg m^2/m
    position: [0.0, 0.0]
    surface: {type: circle, radius: 0.01, nodes: 64}
constraints:
  - {type: lock, body: disc, coordinate: y}
  - {type: lock, body: disc, coordinate: theta}
forces:
  - {type: spring, body: disc, other: ground, other_point: [0.0, 0.0], stiffness: 20.0,
     rest_length: 0.0}
solver:
  rho_inf: 0.9
  coupling: linearized
fluid:
  model: mock-drag
  U: [0.5, 0.0]       # m/s
  c: 5.0              # N s/m^3
  dt: 1.0e-3          # s
output:
  file: ../results/demo_spring_disc.h5
  snapshot_interval: 0.1
