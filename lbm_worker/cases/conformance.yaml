# SETUP fluid map for the protocol conformance suite with the lbm model: a closed 6 mm x 6 mm
# box of a viscous liquid (nu = 1e-3 m^2/s) around the mock disc (radius 1 mm at the origin,
# moving at (0.05, -0.02) m/s and turning at 3 rad/s). Coarse on purpose: 24 x 24 lattice,
# LB step 1.04e-5 s at tau = 1 (the suite's 1e-3 s coupling step is split into 97 LB steps).
#   pytest --pyargs protocol.conformance \
#     --worker-cmd ".venv/bin/lbm-worker --connect {endpoint} --outdir {tmpdir}" \
#     --worker-fluid lbm_worker/cases/conformance.yaml
model: lbm
dx: 2.5e-4            # m
rho0: 1000.0          # kg/m^3
mu: 1.0               # Pa s
tau: 1.0              # -
v_ref: 0.1            # m/s (lattice Mach 0.007)
domain:
  lo: [-3.0e-3, -3.0e-3]
  hi: [3.0e-3, 3.0e-3]
  periodic: [false, false]
