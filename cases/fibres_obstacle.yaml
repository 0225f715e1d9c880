# The paper's Example 2, left (Schoergenhumer et al. 2013, section 3.2 and Fig. 4 left): a set
# of flexible fibres (ANCF beams) carried by a channel flow, periodic in x for the fluid,
# around a rigid, fixed obstacle (a bar), with fibre-fibre and fibre-wall/obstacle contact.
# The paper gives no dimensions or numbers for it; this case chooses them (SI units):
#   channel 400e-6 x 100e-6 m, walls at y = 0 and y = b = 100e-6 m, periodic in x;
#   water-like fluid rho0 = 1000 kg/m^3, mu = 1e-3 Pa s, driven by the body force of the
#   paper's eq. 15, g = 12 nu vbar / b^2 = 120 m/s^2 for a mean speed vbar = 0.1 m/s of the
#   empty channel: Re = vbar b / nu = 10 (the obstacle slows it);
#   obstacle: a fixed bar 10e-6 x 40e-6 m at x = 170e-6 ... 180e-6, y = 30e-6 ... 70e-6;
#   20 fibres, length 30e-6 m, thickness 3e-6 m (3 dx), 10 ANCF elements each, E = 2e5 Pa,
#   rho_s = 1000 kg/m^3 (neutrally buoyant: the body force acts on them too), starting
#   upstream of the bar in 4 columns x 5 rows at angles -25 ... 25 degrees;
#   bending stiffness against the flow: f L^3 / (8 E I) ~ 0.1 for the drag per length
#   f ~ mu vbar / thickness, so the fibres bend visibly where they wrap the bar.
# The fibres travel about 250e-6 m in 2.5e-3 s and the run ends before the first of them
# reaches the periodic end of the box (the structure is not periodic).
# No surface tension, an incompressible Newtonian fluid modelled weakly compressible (c0 =
# 10 v_ref, density variations below 1 %).
name: fibres_obstacle
description: 20 flexible fibres in a periodic channel flow around a fixed bar (paper Fig. 4 left)
time:
  end: 2.5e-3           # s
  dt: auto
  substeps: 1
gravity: [120.0, 0.0]   # m/s^2, the fluid's body force on the fibres too (neutral buoyancy)
bodies:
  - type: rigid
    name: bar
    mass: 4.0e-7          # kg/m (10e-6 x 40e-6 m at 1000 kg/m^3; held fixed)
    inertia: 5.67e-17     # kg m^2/m (m (a^2 + b^2) / 12)
    position: [175.0e-6, 50.0e-6]
    surface:
      type: polyline
      points: [[-5.0e-6, -20.0e-6], [5.0e-6, -20.0e-6], [5.0e-6, 20.0e-6], [-5.0e-6, 20.0e-6]]
  - &fibre             # the first fibre; the others repeat it (<<: *fibre) at their place
    type: ancf_beam
    name: f01
    start: [8.905e-6, 8.870e-6]
    end: [37.095e-6, 19.130e-6]
    elements: 10
    E: 2.0e5            # Pa
    A: 3.0e-6           # m^2 per depth (= thickness)
    I: 2.25e-18         # m^4 per depth (= thickness^3 / 12)
    density: 1000.0     # kg/m^3
    surface: {type: faces, thickness: 3.0e-6, per_element: 3}
  - {<<: *fibre, name: f02, start: [8.511e-6, 35.882e-6], end: [37.489e-6, 28.118e-6]}
  - {<<: *fibre, name: f03, start: [8.057e-6, 48.693e-6], end: [37.943e-6, 51.307e-6]}
  - {<<: *fibre, name: f04, start: [9.405e-6, 74.339e-6], end: [36.595e-6, 61.661e-6]}
  - {<<: *fibre, name: f05, start: [8.228e-6, 83.395e-6], end: [37.772e-6, 88.605e-6]}
  - {<<: *fibre, name: f06, start: [42.057e-6, 15.307e-6], end: [71.943e-6, 12.693e-6]}
  - {<<: *fibre, name: f07, start: [43.405e-6, 25.661e-6], end: [70.595e-6, 38.339e-6]}
  - {<<: *fibre, name: f08, start: [42.905e-6, 55.130e-6], end: [71.095e-6, 44.870e-6]}
  - {<<: *fibre, name: f09, start: [42.511e-6, 64.118e-6], end: [71.489e-6, 71.882e-6]}
  - {<<: *fibre, name: f10, start: [42.000e-6, 86.000e-6], end: [72.000e-6, 86.000e-6]}
  - {<<: *fibre, name: f11, start: [76.228e-6, 16.605e-6], end: [105.772e-6, 11.395e-6]}
  - {<<: *fibre, name: f12, start: [76.905e-6, 26.870e-6], end: [105.095e-6, 37.130e-6]}
  - {<<: *fibre, name: f13, start: [77.405e-6, 56.339e-6], end: [104.595e-6, 43.661e-6]}
  - {<<: *fibre, name: f14, start: [76.057e-6, 66.693e-6], end: [105.943e-6, 69.307e-6]}
  - {<<: *fibre, name: f15, start: [76.511e-6, 82.118e-6], end: [105.489e-6, 89.882e-6]}
  - {<<: *fibre, name: f16, start: [110.511e-6, 17.882e-6], end: [139.489e-6, 10.118e-6]}
  - {<<: *fibre, name: f17, start: [110.000e-6, 32.000e-6], end: [140.000e-6, 32.000e-6]}
  - {<<: *fibre, name: f18, start: [111.405e-6, 43.661e-6], end: [138.595e-6, 56.339e-6]}
  - {<<: *fibre, name: f19, start: [110.057e-6, 69.307e-6], end: [139.943e-6, 66.693e-6]}
  - {<<: *fibre, name: f20, start: [110.228e-6, 83.395e-6], end: [139.772e-6, 88.605e-6]}
constraints:
  - {type: lock, body: bar, coordinate: x}
  - {type: lock, body: bar, coordinate: y}
  - {type: lock, body: bar, coordinate: theta}
# Mechanical contact (docs/mbs.md, "Contact"): fibre-fibre (a fibre with itself too),
# fibre-bar and fibre-wall (the fluid's walls are contact walls as well); penalty stiffness
# by the default rule (E / h, or the time-step rule if softer), a damped contact (e = 0.5)
# and Coulomb friction mu = 0.3. The fluid knows nothing of it.
contact:
  restitution: 0.5
  friction: 0.3
solver: {coupling: linearized}
fluid:
  model: sph
  dx: 1.0e-6            # m: 100 particles per width, 3 across a fibre
  rho0: 1000.0          # kg/m^3
  mu: 1.0e-3            # Pa s
  v_ref: 0.2            # m/s, expected peak speed (c0 = 10 v_ref)
  gravity: [120.0, 0.0] # m/s^2, eq. 15 with vbar = 0.1 m/s
  # the particles packed evenly around the slanted fibres before the first step (docs/sph.md,
  # "Packing"): unpacked, the wall gap leaves out 1.6 % of the fluid beside them, the confined
  # fluid goes into tension filling it (mean pressure -24 Pa at 0.2 ms) and a cavity opens
  # behind the bar at 1.6 ms; packed, +0.5 Pa at 0.2 ms (docs/fibres.md, "Status")
  initial: {pack: true}
  domain: {lo: [0.0, 0.0], hi: [400.0e-6, 100.0e-6], periodic: [true, false]}
  walls:
    - {name: bottom, points: [[0.0, 0.0], [400.0e-6, 0.0]]}
    - {name: top, points: [[0.0, 100.0e-6], [400.0e-6, 100.0e-6]]}
output:
  every: 20
  file: ../results/fibres_obstacle.h5
  snapshot_interval: 2.5e-5
