"""The prose of the Table 1 report (docs/validation.md): its head (how the runs were made,
the reference, the variants), the discussion of case 4 and the analysis of the SPH numbers.

The numbers quoted here were read off the runs recorded in docs/validation.md; the tables
beside them are computed from the runs each time the report is written.
"""

MD_HEAD = """# Validation: the paper's Table 1 and Fig. 3 (rigid and deformable cell)

Written by `{command}` on {date} ({machine}). To make every run again (each line writes
its own results folder; `--merge` gathers them into results/validation):

    PY=.venv/bin/python; V=benchmarks/validate_table1.py
    $PY $V --variants sph-ff sph-ff-tc sph-dummy --cases 1 2 3 --rerun
    $PY $V --variants sph-dw-pb --cases 1 2 --ppw 25 50 --results results/validation_dw
    $PY $V --variants sph-dw-pb --cases 1 2 --ppw 100 --end 4e-3 --results results/validation_dwL
    $PY $V --variants sph-dw-pb --cases 3 --ppw 50 --results results/validation_dw3
    $PY $V --variants sph-dwm-pb --cases 1 2 --ppw 50 --results results/validation_dwm
    $PY $V --variants sph-ff-pb sph-dummy-pb --cases 2 --ppw 50 --results results/validation_pb
    $PY $V --variants lbm lbm-elastic --cases 4 --ppw 50 100 --results results/validation_c4lb
    $PY $V --variants sph-dummy --cases 4 --ppw 50 --results results/validation_c4sph
    $PY $V --variants sph-dw sph-dwr sph-dw-tv4k --cases 1 2 --ppw 50 --results results/validation_n
    $PY $V --variants sph-dwc --cases 2 --ppw 50 --results results/validation_m2
    $PY $V --variants sph-dwc-tv --cases 1 2 --ppw 25 50 --results results/validation_ct
    $PY $V --variants sph-dwc-tv --cases 1 2 --ppw 100 --end 3e-3 --results results/validation_ctL
    $PY $V --variants sph-dwc-tv --cases 3 --ppw 50 --results results/validation_ct3
    $PY $V --variants sph-dwrc-tv --cases 1 2 --ppw 50 --results results/validation_rc
    $PY $V --variants sph-dwrc-tv --cases 1 2 --ppw 100 --end 2.5e-3 --results results/rcL
    $PY benchmarks/lbm_validation.py --cells 25 50 100 200 --case3 50 100
    $PY $V --adopt results/lbm_validation lbm
    $PY $V --merge results/validation_dw   # and so on for each folder

(SPH at 100 per width: 20-28 min per case on one core; the whole set about 5 hours on
this 2-core machine. Run at most two at once, with `NUMBA_NUM_THREADS=1`.) The script alone,
`$PY $V`, runs the paper's model (`sph-ff`), the most accurate SPH set (`sph-dwrc-tv`) and
the lattice Boltzmann worker for cases 1-4 at 25, 50 and 100 per width, each to the case's
end time (2 ms for cases 1-2; the `sph-dwrc-tv` runs at 100 per width recorded here went
to 2.5 ms).
Every number below comes from a coupled run (`mbs-server run` with its local worker) of
`cases/paper_case{{1,2,3,4}}_*.yaml` (or `cases/lbm_case*.yaml`) at the resolution given
(particles or cells per channel width, `fluid.dx = 50e-6 / ppw`); the reference is the
converged finite element solution of docs/physics.md, section 2 (Fluent matches it; the
values: `fsi_common/table1_reference.py`). Case set-up as docs/physics.md reads the paper:
periodic channel driven by the body force of eq. 15 (g = 12 nu vbar / b^2), no buoyancy term
in the cell force, case 1 turning counter-clockwise at +62800 rad/s, forces per unit depth.

Fluid variants (docs/sph.md for each model). Two of them are the fluid's schemes
(docs/sph.md, "Schemes"): `sph-dwrc-tv` is `scheme: accurate`, the default, and `sph-ff` is
`scheme: paper`, which the paper's case files set; `mbs-server run case.yaml --scheme
accurate` runs a paper case with the default. The variants with a background pressure
(`-pb`), Morris's no-slip rule (`sph-dwm-pb`) and `sph-dw-tv4k` were pruned with their keys;
their rows below are their last numbers, and they can no longer be run.

* `sph-ff`: the paper's model, force fields (eq. 7-8) on the cell and the walls;
* `sph-ff-tc`: the same plus the viscous traction that the Morris viscous term does not pass
  to a moving curved surface (`traction_correction: true`);
* `sph-dummy`: the cell as dummy particles (Adami, Hu & Adams 2012; `solid_model: dummy`)
  with the traction correction; the walls keep their force fields;
* `sph-ff-pb`, `sph-dummy-pb`: `sph-ff` and `sph-dummy` with a background pressure of 450 Pa;
* `sph-dw-pb`: the cell and the walls as dummy particles (`wall_model: dummy`), the traction
  correction and a background pressure of 450 Pa;
* `sph-dw`: as `sph-dw-pb` without the background pressure; `sph-dwr`: the same with the
  mirror-point no-slip rule on the cell (`no_slip: mirror`); `sph-dwc`: the same with the
  cell's viscous reactions at the pair midpoints (`midpoint_torque: true`);
* `sph-dw-tv4k`: `sph-dw` with the transport velocity (`p_transport: 4000`, Adami, Hu &
  Adams 2013) instead of a background pressure;
* `sph-dwc-tv`: `sph-dw` with both, the midpoint torque and the transport velocity;
  `sph-dwrc-tv`: the same with the mirror-point no-slip rule on the cell;
* `lbm`: the immersed-boundary lattice Boltzmann worker (docs/lbm.md); `lbm-elastic`: case
  4 without the cell's material damping.

"""


MD_CASE4 = """
The free cell of case 3 made deformable (`cases/paper_case4_deformable_cell.yaml`,
`cases/lbm_case4_deformable_cell.yaml`): a plane-stress disc, E = 33 kPa, nu = 0.45, rho_s =
rho0, Saint Venant-Kirchhoff, 108 Q9 elements (48 surface nodes), Kelvin-Voigt damping of
1e-7 s (docs/flexible.md). Measures (`python -m mbs_server.measures results.h5`): the
centroid, the rotation theta of the polar decomposition of the area-averaged deformation
gradient, and the Taylor deformation D = (l1 - l2) / (l1 + l2) of its stretch, with the
inclination of the major axis. The rotation rate and the final y are fitted over the last
0.25 ms; the rigid cell's are from the case-3 run in the same fluid at the same resolution
(dashed lines). `lbm-elastic` is the same cell without the damping.

What the runs show:

* **The cell hardly deforms at E = 33 kPa.** The capillary number mu gamma / E, with the
  shear rate at the final position (about 3.7e4 1/s), is about 1e-3. The lattice Boltzmann
  runs give a Taylor parameter of 0.0013 at the end, and 0.006-0.008 in the start-up
  transient. The deformable cell ends 0.016 um (3e-4 b) nearer the centre line than the
  rigid one, at 50 and at 100 cells per width. That is the paper's direction ("settles closer
  to the centre line"), but far below what resolution changes: 50 and 100 per width differ
  by 0.27 um. It turns 0.3 % slower than the rigid cell.
* **The damping changes nothing measurable.** `lbm` against `lbm-elastic`: the final y
  agrees to 0.001 um, and the Taylor parameter agrees to its fourth digit after the
  transient.
* **SPH** (dummy-particle cell, 50 per width) follows its own rigid case-3 run, as the
  lattice Boltzmann runs do: the same fast initial rise, then 0.4 um below it at the end,
  still rising (0.6 um over the last 0.25 ms).
  Its Taylor parameter is 2-2.5 times the lattice Boltzmann one, since the SPH pressure
  noise shakes the soft cell. Both SPH cells turn about 14 % slower than in the lattice
  Boltzmann fluid (see "What limits the SPH numbers" below).
"""


MD_ANALYSIS = """
## What limits the SPH numbers, and what changed

* **All six targets met at 100 per width: `sph-dwrc-tv`.** Dummy cell and walls, the
  mirror-point no-slip rule on the cell, the viscous reactions at the pair midpoints and the
  transport velocity (`p_transport: 4000`). From 25 to 50 to 100 per width (100 per width
  to 2.5 ms, averages over 1.25-2.5 ms; 25 and 50 to 2 ms):
  - case 1: fx -17.8, -0.7, -0.1 %; fy -53, -2.5, -2.0 %; m -11.1, +1.5, -0.0 %;
  - case 2: fx -7.9, -2.0, +0.2 %; fy -18.0, -2.8, +0.8 %; m -12.6, -5.0, +1.0 %.

  Every error shrinks with resolution, and at 100 per width every one is within its target
  (3 % for fx and m, 5 % for fy), with standard errors of the time averages of 0.03-0.11 %.
  Both flow rates are 1.3 % above the reference's. The paper's
  own MBD-SPH missed case 1's lift by 29 %. Case 3 with it at 50 per width stays within
  2.63 % of b of the IB-LB trajectory (target 3 %) and ends 0.65 um below it; the free cell
  turns at -17,085 rad/s, 3.5 % slower than in the IB-LB fluid (`sph-dwc-tv`, without the
  mirror rule: -17,720). How each piece got there follows.
* **`sph-dwc-tv`: two causes found and removed.** Dummy cell and walls, the
  cell's viscous reactions at the pair midpoints and the transport velocity. From 25 to 50
  to 100 per width (100 per width to 3 ms, averages over 1.5-3 ms):
  - case 1: fx -15.0, +0.2, +0.9 %; fy -68, -11.9, -5.0 %; m -24.1, -1.7, -0.3 %;
  - case 2: fx -8.7, -2.3, +1.2 %; fy -20.3, -3.4, +1.7 %; m -15.4, -3.5, +3.6 %.

  At 100 per width four of the six numbers meet their targets. Case 1's lift misses its
  5 % by 0.02 points (-5.02 ± 0.08 %), and case 2's torque its 3 % by 0.6 points: it changes
  sign between 50 and 100 per width, so that error does not shrink. The free cell of case 3
  at 50 per width now turns at -17,720 rad/s over the last 0.25 ms, against -17,622 (50) and
  -17,712 (100 cells per width) in the IB-LB fluid, where `sph-dummy` gave -15,119 and
  `sph-dw-pb` -16,260. It stays within 2.36 % of b of the IB-LB trajectory (target 3 %) and
  ends 0.59 um below it, still rising.
  - *The background pressure slowed the flow.* In the table of mean velocities below, at 50
    and 100 per width, the runs with `p_background: 450` have flow rates 1.9-5.0 % (dummy
    walls) and 6.1-8.0 % (force-field walls) below the reference's; with dummy walls and no
    background pressure (`sph-dw`, `sph-dwr`, `sph-dwc`) they are within 1.3 %. On the
    disordered particles round and behind the cell a uniform pressure in the momentum
    equation acts as a random force that the viscosity damps. The lifts followed. Taking the
    cell's force relative to the background pressure was tried too (commit d855409: case 2
    at 50 per width, fx -5.6 %, fy -24 % over 1.5-2 ms). It made things worse, because that
    part of the exchange with the fluid is real momentum. The transport velocity (Adami, Hu &
    Adams 2013; docs/sph.md) keeps the particles even without entering the momentum equation:
    `sph-dw-tv4k` against `sph-dw-pb` at 50 per width, case 1's lift -11.8 % against -29.3 %.
    It leaves the flow rate 1-2 % high at 50 and 100 per width (3-8 % at 25).
  - *The torque was measured at the wrong radius.* Morris's viscous pair force is not
    central. Its reaction, taken at the dummy, acts on a lever arm up to a kernel support
    inside the cell. With `midpoint_torque` it acts at the midpoint of each dummy-fluid pair,
    near the surface. Case 2's torque at 50 per width goes from -24.4 % (`sph-dw`) to -10.5 %
    (`sph-dwc`), with fx and fy unchanged, and from -17.4 % (`sph-dw-tv4k`) to -3.5 %
    (`sph-dwc-tv`). Taylor-Couette, torque / exact, goes from 0.897 to 0.927 at R1 = 4 dx and
    from 0.960 to 0.981 at 8 dx (docs/sph.md). The midpoint is a modelling choice (docs/sph.md
    discusses it), but the free cell's rotation rate above is an independent check of it.
  - The mirror-point no-slip rule (`sph-dwr`) helps less: against `sph-dw` at 50 per width,
    case 2's torque -21.5 % against -24.4 %, case 1's lift -18.7 % against -27.0 %.
* **The wake cavitates.** The velocity snapshot above shows it: behind the cell the
  particles have let go and left a void, about 1.6 times the cell's area in case 2 at 50 per
  width (table below). Tait's law has no background pressure here (`p_background: 0`),
  so the wake's pressure drop of a few hundred Pa is a tension, and SPH particles under
  tension separate (the tensile instability). The void changes the wake, so the drag of
  both SPH models stays 6-12 % low in case 2 and does not converge. The pressure noise of
  weakly compressible SPH at c0 = 10 v_ref is of the same order as these pressure
  differences. It is the likeliest cause of the lift's scatter and of the run that blew up.
  A background pressure is the usual remedy (Morris et al. 1997 use one for the same reason).
  It was tried in case 2 at 50 per width with 450 Pa (`sph-ff-pb`, `sph-dummy-pb`). The
  void is gone: the empty area falls from 1.6-1.7 to 0.1 cell areas (table below). The
  dummy cell's drag moves from -11.7 % to -1.3 %, but the lift and torque move away from
  the reference. The force-field walls then
  hold 450 Pa by pushing their first rows into the repulsion range, where their friction
  rule no longer applies.
* **Dummy-particle walls** (`sph-dw-pb`: cell and walls as dummy particles, 450 Pa). The
  walls carry the background pressure as a pressure. Their Poiseuille start-up converges as
  the force fields' does: 0.26 % steady error at 100 per width (docs/sph.md). Without the
  wall-friction limit the step at 100 per width is the acoustic one, 35,200 steps instead of
  62,961, 10-12 min per run. The averages are steadier, with standard errors of
  0.2-1.7 %. From 25 to 50 to 100 per width:
  - case 1: fx -10.8, +1.2, +0.8 %; fy -66, -29, -21 %; m -27, +1.3, +6.9 %;
  - case 2: fx -4.4, +2.2, +2.3 %; fy -27, -11, -14 %; m -30, -13, +2.9 %.

  At 100 per width three of the six numbers meet their targets: both drags and case 2's
  torque. Both lifts and case 1's torque do not. The runs at 100 per width go to 4 ms
  (`--end 4e-3`, averages over 2-4 ms). In the 2 ms runs (averages over 1-2 ms) the drags
  were still drifting, at +3.2 % and +6.5 %. Case 2's lift read -7.4 % and its torque
  -0.5 % there, so a 2 ms window is too short for this variant.
  Morris's no-slip rule (`sph-dwm-pb`, 50 per width) does no better. In case 3 at 50 per
  width the free cell stays within 2.8 % of b of the IB-LB trajectory (target 3 %; 4.45 %
  with `sph-dummy`). It ends 0.9 um (1.9 % of b) below it and still rising.
* **The torque of a shear flow on the cell is too small.** The free cell of case 3 at 50
  per width turns slower in SPH than in the lattice Boltzmann fluid: -15,100 rad/s
  (`sph-dummy`) and -16,300 (`sph-dw-pb`) against -17,700, over the last 0.25 ms. Yet it
  sits nearer the wall, where the shear is stronger. Case 4 shows the same. At 50 per width,
  and with `sph-dummy` at 100, the fixed cell's torque in case 2 is 13-18 % low. A split of
  the dummies' reaction (docs/sph.md, `benchmarks/dummy_force_split.py`) finds the viscous
  pair terms carrying 0.64 (25 per width) and 0.80 (50) of the reference torque. The
  pressure pair terms add a spurious +0.06 to +0.08. Most of it was the lever arm of the
  viscous reactions: see `midpoint_torque` above.
* **Torque on a turning cell.** The Morris viscous term (this SPH's default, docs/sph.md) is
  the Laplacian `div(mu grad v)`. Its pair forces, and the force fields calibrated to them,
  pass a surface the traction of `mu grad v` instead of `mu (grad v + grad v^T)`. The flow
  is the same, but a turning body misses `-2 mu omega A` of torque, which is half of
  `4 pi mu omega R^2`. `sph-ff` shows it in case 1: the torque is 38-47 % low. The correction
  is exact and costs nothing (`traction_correction`, on by default). With it, `sph-ff-tc`
  gets case 1's torque within 1 %. Taylor-Couette, torque / exact, without -> with it
  (benchmarks/taylor_couette.py, docs/sph.md): at R1 = 8 dx force fields 0.46 -> 0.91 and
  dummy particles 0.52 -> 0.96.
* **The paper's force-field cell cannot carry the turning cell's lift.** In `sph-ff` and
  `sph-ff-tc` the lift of case 1 has the wrong sign at 25 and 50 per width. The friction
  field is calibrated for a flat wall whose first particle rows sit at dx/2 and 3dx/2.
  Round a cell of 2-8 dx radius the particles are not in rows, and each one's friction
  depends on how far it happens to be.
* **Dummy particles** (`sph-dummy`, Adami et al. 2012) give the cell a no-slip condition and
  a pressure that do not depend on where the neighbours sit. From 25 to 100 per width every
  error shrinks, except case 2's lift, which is within 3 % at 50 and 100. At 100 per width
  case 1's torque (-0.2 %) and case 2's lift (+2.6 %) meet their targets. The drag of both
  cases (-5 % and -7 %), case 1's lift (-29 %) and case 2's torque (-18 %) do not.
* **Stability at 100 per width.** With the smallest of the separate time-step limits, every
  SPH run at 100 per width threw a particle out: case 1 with force fields at step 1599. The
  fluid's viscosity and the walls' friction damp the same particles, so their rates add.
  The combined limit (docs/sph.md) halves the step there, and the `sph-dummy` runs at 100
  per width (62,961 steps) go through. `sph-ff` has not been run at 100 per width with it.
  Without the force fields' repulsion, dummy solids also let particles in: the "guard" of
  docs/sph.md keeps it.
* **The lattice Boltzmann reference** (`lbm`) meets its 1 % target at 100 cells per width in
  all six numbers and converges at second order. Its numbers are from
  `benchmarks/lbm_validation.py`, which runs the same `mbs-server run`.
"""
