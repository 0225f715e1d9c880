# SETUP fluid map for the protocol conformance suite and the mock server's scripted run:
# a 6 mm x 6 mm free-surface blob of water around the mock disc (radius 1 mm at the origin,
# moving at (0.05, -0.02) m/s and turning at 3 rad/s). Coarse on purpose: 24 x 24 lattice.
#   pytest --pyargs protocol.conformance \
#     --worker-cmd ".venv/bin/sph-worker --connect {endpoint} --outdir {tmpdir}" \
#     --worker-fluid sph_client/cases/conformance.yaml
model: sph
dx: 2.5e-4            # m
rho0: 1000.0          # kg/m^3
mu: 1.0e-3            # Pa s
v_ref: 0.1            # m/s  -> c0 = 1 m/s
domain:
  lo: [-3.0e-3, -3.0e-3]
  hi: [3.0e-3, 3.0e-3]
  periodic: [false, false]
