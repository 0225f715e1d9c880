# The case the conformance suite runs when it tests mbs-server as a server: a disc moved by
# a prescribed motion (so it does not depend on the forces the suite's fake worker returns),
# 20 coupling steps, the mock drag fluid.
name: conformance
time: {end: 0.02, dt: 1.0e-3}
bodies:
  - type: rigid
    name: disc
    mass: 0.05
    inertia: 2.5e-6
    position: [0.0, 0.0]
    surface: {type: circle, radius: 0.01, nodes: 16}
constraints:
  - {type: prescribed, body: disc, coordinate: x, motion: {rate: 0.05}}
  - {type: prescribed, body: disc, coordinate: y, motion: {amplitude: 0.001, omega: 30.0}}
  - {type: prescribed, body: disc, coordinate: theta, motion: {rate: 3.0}}
fluid: {model: mock-drag, U: [0.2, 0.0], c: 2.5, dt: 1.0e-3}
output: {snapshot_interval: 0.01, checkpoint_interval: 0.01}
