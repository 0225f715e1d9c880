"""Mechanical contact (mbs_server.contact): impacts against the spring-dashpot restitution,
energy, penetration at rest, friction on an incline against Coulomb's law, self-contact, the
broad phase against brute force, the tangents against central differences."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from mbs_server.ancf import ANCFBeam2D
from mbs_server.bodies import RigidBody2D
from mbs_server.broadphase import brute_pairs, grid_pairs
from mbs_server.contact import Contact, damping_ratio
from mbs_server.integrator import GeneralizedAlpha
from mbs_server.system import System

H = 1e-3  # fibre thickness, m (per unit depth: A = h, I = h^3 / 12)
RHO = 1000.0


def fibre(name, start, end, elements, E=1e11, velocity=(0.0, 0.0)):
    return ANCFBeam2D(name, start, end, elements, E, H, H**3 / 12, RHO, velocity=velocity)


def mean_velocity(body, v, axis=1):
    """Centre-of-mass velocity of a body along x (0) or y (1): t^T M v / t^T M t."""
    t = body.translation((1.0, 0.0) if axis == 0 else (0.0, 1.0))
    M = body.mass_matrix()
    return float(t @ (M @ v) / (t @ (M @ t)))


def impact(e: float, dt: float = 1e-5):
    """Two parallel 5 mm fibres (4 and 5 elements, so that their nodes do not face each
    other) approach side by side at 0.2 m/s and bounce: (restitution, E_after / E_before,
    the largest overlap / h)."""
    s = System()
    a = s.add(fibre("a", (0.0, 0.0), (5e-3, 0.0), 4, velocity=(0.0, 0.1)))
    b = s.add(fibre("b", (0.0, 1.5e-3), (5e-3, 1.5e-3), 5, velocity=(0.0, -0.1)))
    c = Contact(restitution=e, dt=dt)
    c.add_beam(a, H)
    c.add_beam(b, H)
    s.add(c)
    s.assemble()
    ig = GeneralizedAlpha(s, rho_inf=1.0)
    st = ig.initialize()
    e0 = s.energy(st.q, st.v).total
    v0 = mean_velocity(b, st.v[b.offset :]) - mean_velocity(a, st.v[: a.ndof])
    worst, newton = 0.0, 0
    for _ in range(int(round(4.6e-3 / dt))):  # 2.5 ms to touch, 0.35 ms of contact
        it = ig.newton_iterations
        st = ig.step(dt)
        newton = max(newton, ig.newton_iterations - it)
        worst = min(worst, c.stats["min_gap"])
    assert c.stats["contacts"] == 0  # apart again
    assert newton <= 4  # the consistent tangent: Newton to rtol 1e-10 in a few iterations
    v1 = mean_velocity(b, st.v[b.offset :]) - mean_velocity(a, st.v[: a.ndof])
    return -v1 / v0, s.energy(st.q, st.v).total / e0, -worst / H


def test_damping_ratio_of_the_spring_dashpot():
    for e in (0.1, 0.5, 0.9):
        z = damping_ratio(e)
        assert math.exp(-math.pi * z / math.sqrt(1 - z * z)) == pytest.approx(e, rel=1e-12)
    assert damping_ratio(1.0) == 0.0


def test_elastic_impact_of_two_fibres_creates_no_energy():
    """Frictionless, e = 1, trapezoidal rule (rho_inf = 1): the energy after the impact is
    at most 1e-3 above that before (measured: +2.4e-4, the trapezoidal rule's error on the
    contact's onset and release at 50 steps per contact period), and the fibres part with
    the speed they met at."""
    e, ratio, overlap = impact(1.0)
    assert ratio <= 1.0 + 1e-3
    assert ratio >= 1.0 - 1e-3
    assert e == pytest.approx(1.0, rel=5e-3)
    assert overlap < 0.05


@pytest.mark.parametrize("e", [0.5, 0.8])
def test_impact_reaches_the_restitution_of_the_case(e):
    """Measured: 0.508 for 0.5, 0.802 for 0.8 (the dashpot's onset over one step)."""
    got, ratio, _ = impact(e)
    assert got == pytest.approx(e, rel=0.05)
    assert ratio == pytest.approx(got**2, rel=0.05)  # the energy of relative motion


def test_fibre_resting_on_a_wall_penetrates_less_than_two_percent():
    """A 2 cm fibre settles under gravity on a two-sided wall (e = 0.2 to damp the bounce):
    its overlap at rest is rho A g / eps (+ the ramp's g0 / 2) within 5 %, and below 2 % of
    the thickness with the default stiffness at dt = 1e-4 s."""
    dt, g = 1e-4, 9.81
    s = System(gravity=(0.0, -g))
    f = s.add(fibre("f", (0.0013, 0.5 * H), (0.0213, 0.5 * H), 8, E=1e9))
    c = Contact(restitution=0.2, dt=dt)
    c.add_beam(f, H)
    c.add_wall([[-0.01, 0.0], [0.05, 0.0]], name="floor")
    s.add(c)
    s.assemble()
    ig = GeneralizedAlpha(s, rho_inf=0.8)
    ig.initialize()
    for _ in range(600):
        st = ig.step(dt)
    overlap = -float(np.mean(c.gaps([st.q])))
    expected = RHO * H * g / c.stiffness + 0.5 * c.ramp
    assert overlap == pytest.approx(expected, rel=0.05)
    assert overlap < 0.02 * H
    assert abs(mean_velocity(f, st.v)) < 1e-4


def block_on_incline(angle_deg, mu, v0, t_end=0.6, dt=1e-3):
    """A 10 cm square block (1 kg/m) on a one-sided incline (solid below) under gravity:
    the times and its speed down the slope."""
    a = math.radians(angle_deg)
    d = np.array([math.cos(a), -math.sin(a)])  # down the slope
    n = np.array([math.sin(a), math.cos(a)])  # out of the slope
    half, mass = 0.05, 1.0
    c = Contact(restitution=0.1, friction=mu, dt=dt)
    s = System(gravity=(0.0, -9.81))
    sq = [[-half, -half], [half, -half], [half, half], [-half, half]]
    b = s.add(RigidBody2D("block", mass, mass * (2 * half) ** 2 / 6, (0, 0, -a)))
    c.add_rigid(b, sq)
    c.add_wall([-2 * d, 3 * d], solid="right", name="incline")
    s.add(c)
    s.assemble()
    # start in equilibrium across the slope: the overlap that carries m g cos a
    overlap = mass * 9.81 * math.cos(a) / (c.stiffness * 2 * half) + 0.5 * c.ramp
    q0 = np.array([*(n * (half - overlap)), -a])
    v = np.array([*(v0 * d), 0.0])
    ig = GeneralizedAlpha(s, rho_inf=0.8)
    ig.initialize(q0=q0, v0=v)
    ts, us = [0.0], [v0]
    for _ in range(int(round(t_end / dt))):
        st = ig.step(dt)
        ts.append(st.t)
        us.append(float(st.v[:2] @ d))
    return np.array(ts), np.array(us), c


def test_block_slides_down_an_incline_at_coulombs_deceleration():
    """tan 20 deg = 0.36 > mu = 0.2: the block accelerates at g (sin a - mu cos a) within 1 %
    (a line fitted to its speed after the first 0.1 s)."""
    t, u, _ = block_on_incline(20.0, 0.2, 0.0)
    a = math.radians(20.0)
    keep = t > 0.1
    slope = np.polyfit(t[keep], u[keep], 1)[0]
    assert slope == pytest.approx(9.81 * (math.sin(a) - 0.2 * math.cos(a)), rel=0.01)


def test_block_decelerates_and_sticks_when_tan_a_below_mu():
    """tan 20 deg = 0.36 < mu = 0.5: from 0.5 m/s down the slope it decelerates at
    g (mu cos a - sin a) within 1 %, then sticks: it creeps at the regularised friction's
    speed v_eps r / sqrt(1 - r^2), r = tan a / mu (1.06 mm/s), within 1 % on average over
    the last 0.3 s."""
    a = math.radians(20.0)
    decel = 9.81 * (0.5 * math.cos(a) - math.sin(a))
    t, u, c = block_on_incline(20.0, 0.5, 0.5, t_end=1.5)
    keep = (t > 0.05) & (u > 0.05)
    slope = np.polyfit(t[keep], u[keep], 1)[0]
    assert slope == pytest.approx(-decel, rel=0.01)
    r = math.tan(a) / 0.5
    creep = float(np.mean(u[t > 1.2]))  # after the rocking of the stop has died down
    assert creep == pytest.approx(c.v_eps * r / math.sqrt(1 - r * r), rel=0.01)
    assert np.all(np.abs(u[t > 1.2]) < 3 * c.v_eps)


def _assembled(c, qs, vs):
    """The element's K and D as dense matrices over the stacked coordinates of its bodies."""
    off = np.cumsum([0] + [len(q) for q in qs])
    K, D = np.zeros((off[-1], off[-1])), np.zeros((off[-1], off[-1]))
    for i, j, k, d in c.tangents(qs, vs, 0.0):
        K[off[i] : off[i + 1], off[j] : off[j + 1]] += k.toarray() if sp.issparse(k) else k
        D[off[i] : off[i + 1], off[j] : off[j + 1]] += d.toarray() if sp.issparse(d) else d
    return K, D


@pytest.mark.filterwarnings("ignore:contact 'contact'.*exceeds:RuntimeWarning")  # deep on purpose
def test_tangents_match_central_differences():
    """Two overlapping fibres, a rigid square pressed into one of them and into a wall, and a
    circle, with damping and friction at random velocities: K = -dQ/dq and D = -dQ/dv
    against central differences of the forces, to 1e-6 of their largest entry."""
    rng = np.random.default_rng(3)
    a = fibre("a", (0.0, 0.0), (0.05, 0.0), 4, E=1e7)
    b = fibre("b", (0.0013, 0.9e-3), (0.0513, 0.9e-3), 5, E=1e7)
    r = RigidBody2D("r", 1.0, 1e-3, (0.02, -0.0104, 0.1))
    disc = RigidBody2D("disc", 0.5, 1e-4, (0.04, 0.0064, 0.0))
    c = Contact(restitution=0.5, friction=0.3, friction_velocity=0.05, dt=1e-5)
    c.add_beam(a, H)
    c.add_beam(b, H)
    c.add_rigid(r, [[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
    c.add_circle(disc, 0.006)
    c.add_wall([[-1.0, -0.03], [1.0, -0.03]], solid="right")
    bodies = [a, b, r, disc]
    qs = [x.q0 + (1e-5 * rng.standard_normal(x.ndof) if x.ndof > 3 else 0) for x in bodies]
    vs = [0.1 * rng.standard_normal(x.ndof) for x in bodies]
    c.forces(qs, vs, 0.0)
    assert c.stats["contacts"] > 10
    K, D = _assembled(c, qs, vs)
    off = np.cumsum([0] + [x.ndof for x in bodies])
    Kf, Df = np.zeros_like(K), np.zeros_like(D)
    for col in range(off[-1]):
        j = int(np.searchsorted(off, col, "right") - 1)
        for which, out in ((0, Kf), (1, Df)):
            h = 1e-9 if which == 0 else 1e-7
            fs = []
            for sgn in (1, -1):
                p = [x.copy() for x in (qs if which == 0 else vs)]
                p[j][col - off[j]] += sgn * h
                f = c.forces(p, vs, 0.0) if which == 0 else c.forces(qs, p, 0.0)
                fs.append(np.concatenate(f))
            out[:, col] = -(fs[0] - fs[1]) / (2 * h)
    assert np.abs(K - Kf).max() <= 1e-6 * np.abs(K).max()
    assert np.abs(D - Df).max() <= 1e-6 * np.abs(D).max()


def test_broad_phase_equals_brute_force():
    """Random chains of capsules in a box, random chain pairs allowed, self-contact with an
    arc-length exclusion: the hashed grid finds exactly the brute-force pairs."""
    rng = np.random.default_rng(7)
    for trial in range(5):
        nch = 30
        starts = rng.uniform(0, 0.04, (nch, 2))
        X, chain, arc, sa, sb, sc = [], [], [], [], [], []
        for ch in range(nch):
            n = int(rng.integers(2, 12))
            steps = rng.normal(0, 2e-3, (n, 2)) + rng.normal(0, 2e-3, 2)
            pts = starts[ch] + np.cumsum(steps, axis=0)
            base = len(X)
            X += list(pts)
            chain += [ch] * n
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            arc += list(np.concatenate([[0], np.cumsum(seg)]))
            for k in range(n - 1):
                sa.append(base + k)
                sb.append(base + k + 1)
                sc.append(ch)
        X = np.array(X)
        chain, arc = np.array(chain), np.array(arc)
        sa, sb, sc = np.array(sa), np.array(sb), np.array(sc)
        radius = rng.uniform(0, 1e-3, nch)
        ok = rng.random((nch, nch)) < 0.7
        skip = np.full(nch, 3e-3)
        args = (X, radius[chain], chain, arc, sa, sb, sc, radius[sc], ok, skip, 5e-4 * trial)
        got = set(zip(*grid_pairs(*args), strict=True))
        ref = set(zip(*brute_pairs(*args), strict=True))
        assert got == ref
        assert len(ref) > 100


def test_fibre_touches_itself_beyond_the_exclusion_only():
    """A fibre folded into a hairpin whose legs overlap by 10 % of the thickness: every
    contact is between the two legs (points farther apart along the fibre than 2 h), its
    overlap is the geometric one, and the forces push the legs apart with no net force.
    Straight, the same fibre has no contact with itself."""
    n_el, leg, R = 12, 0.02, 0.45 * H
    length = 2 * leg + math.pi * R
    f = fibre("f", (0.0, 0.0), (length, 0.0), n_el, E=1e7)
    c = Contact(dt=1e-5)
    c.add_beam(f, H, per_element=4)
    c.forces([f.q0], [np.zeros(f.ndof)], 0.0)
    assert c.stats["contacts"] == 0

    def hairpin(s):  # leg along +x at y = 0, half circle of radius R, leg back at y = 2R
        if s <= leg:
            return (s, 0.0), (1.0, 0.0)
        if s <= leg + math.pi * R:
            ph = (s - leg) / R
            return (leg + R * math.sin(ph), R - R * math.cos(ph)), (math.cos(ph), math.sin(ph))
        return (leg - (s - leg - math.pi * R), 2 * R), (-1.0, 0.0)

    q = np.concatenate([np.concatenate(hairpin(s)) for s in np.linspace(0, length, n_el + 1)])
    Q = c.forces([q], [np.zeros(f.ndof)], 0.0)[0]
    assert c.stats["contacts"] > 10
    pts = c._evaluate([q], None, False)["pts"]
    arcs = c._arc
    for i, a_, b_ in pts:
        assert min(abs(arcs[i] - arcs[a_]), abs(arcs[i] - arcs[b_])) > 2 * H
    # the straight legs (away from the bend) overlap by h - 2R
    assert np.median(c.gaps([q])) == pytest.approx(2 * R - H, rel=0.02)
    fy = Q[1::4]
    assert abs(fy.sum()) < 1e-9 * np.abs(fy).max()
    nodes_y = q[1::4]
    assert np.all(fy[nodes_y < 0.5 * R] <= 1e-12)  # the lower leg is pushed down
    assert np.all(fy[nodes_y > 1.5 * R] >= -1e-12)  # the upper one up


def contact_case():
    """A fibre 0.1 mm above the fluid's floor and a rigid square, under gravity."""
    return {
        "name": "contact_case",
        "time": {"end": 0.03, "dt": 1e-4},
        "gravity": [0.0, -9.81],
        "bodies": [
            {
                "type": "ancf_beam",
                "name": "fibre",
                "start": [0.0013, 0.0006],
                "end": [0.0213, 0.0006],
                "elements": 8,
                "E": 1e9,
                "A": H,
                "I": H**3 / 12,
                "density": RHO,
            },
            {
                "type": "rigid",
                "name": "block",
                "mass": 1.0,
                "inertia": 1e-3,
                "position": [0.05, 0.2],
                "surface": {"type": "polyline", "points": [[0, 0], [0.01, 0], [0, 0.01]]},
            },
        ],
        "fluid": {"model": "mock-drag", "walls": [{"name": "floor", "points": [[-1, 0], [1, 0]]}]},
        "contact": {"restitution": 0.2, "exclude": [["block", "floor"]]},
    }


def test_case_contact_section_builds_and_the_fibre_lands(write_case):
    """The section builds one Contact (thickness sqrt(12 I / A) = h, the fluid's floor as a
    wall, the time step's stiffness); the fibre falls 0.1 mm onto the floor and rests there
    with the overlap rho A g / eps + g0 / 2 (within 5 %)."""
    from mbs_server.case import load_case
    from mbs_server.case_build import build_system

    case = load_case(write_case(contact_case()), check_fluid_section=False)
    s = build_system(case)
    (c,) = [fe for fe in s.force_elements if isinstance(fe, Contact)]
    assert c.stiffness == pytest.approx(0.5 * RHO * H * (2 * math.pi / (50 * 1e-4)) ** 2)
    ig = GeneralizedAlpha(s, rho_inf=0.8)
    ig.initialize()
    for _ in range(300):
        st = ig.step(1e-4)
    q = [st.q[b.offset : b.offset + b.ndof] for b in c.bodies()]
    overlap = -float(np.mean(c.gaps(q)))
    assert overlap == pytest.approx(RHO * H * 9.81 / c.stiffness + 0.5 * c.ramp, rel=0.05)


@pytest.mark.parametrize(
    "edit, needles",
    [
        (lambda c: c["contact"].update(stifness=1.0), ["contact.stifness", "unknown key"]),
        (lambda c: c["contact"].update(restitution=1.5), ["contact.restitution", "1.5", "<= 1"]),
        (lambda c: c["contact"].update(friction=-0.1), ["contact.friction", ">= 0"]),
        (lambda c: c["contact"].update(stiffness="soft"), ["contact.stiffness", "'auto'"]),
        (lambda c: c["contact"].update(bodies=["rod"]), ["contact.bodies[0]", "'rod'", "fibre"]),
        (lambda c: c["contact"].update(exclude=[["fibre"]]), ["contact.exclude[0]", "pair"]),
        (
            lambda c: c["contact"].update(exclude=[["fibre", "roof"]]),
            ["contact.exclude[0]", "'roof'", "floor"],
        ),
        (
            lambda c: c["contact"].update(walls=[{"points": [[0, 0]]}]),
            ["contact.walls[0].points", "[x, y]"],
        ),
        (
            lambda c: c["contact"].update(walls=[{"points": [[0, 0], [1, 0]], "solid": "up"}]),
            ["contact.walls[0].solid", "'up'", "none, right, left"],
        ),
        (
            lambda c: c["fluid"].update(walls=[{"points": 3}]),
            ["fluid.walls[0].points", "3", "contact.fluid_walls"],
        ),
        (
            lambda c: (c["bodies"].pop(0), c["time"].update(dt="auto")),
            ["contact.stiffness", "'auto' needs", "N/m^3"],
        ),
        (
            lambda c: c["bodies"][1].pop("surface"),
            ["contact.bodies[1]", "no surface"],
        ),
    ],
)
def test_bad_contact_keys_are_named(write_case, edit, needles):
    from mbs_server.case import load_case
    from mbs_server.schema import CaseError

    c = contact_case()
    if "no surface" in needles:
        c["contact"]["bodies"] = ["fibre", "block"]
        c["contact"]["exclude"] = []
    edit(c)
    with pytest.raises(CaseError) as ei:
        load_case(write_case(c), check_fluid_section=False)
    msg = str(ei.value)
    for n in needles:
        assert n in msg, f"{n!r} not in: {msg}"


@pytest.mark.e2e
@pytest.mark.slow  # over 4 s: the fast tier stays under 90 s
def test_coupled_run_disc_held_by_a_contact_wall(tmp_path, shipped_case, write_case, run_case):
    """The demo's disc on a spring, dragged by the mock fluid towards x_eq = c P U / k =
    7.9 mm, meets a contact wall at x = 14 mm (the disc's edge at 4 mm): a coupled
    `mbs-server run` ends with it resting on the wall, where drag - spring = the contact's
    force k_c (delta - g0 / 2), k_c = eps R (within 2 % of the overlap)."""
    import h5py

    c = shipped_case("demo_spring_disc")
    c["time"]["end"] = 1.5
    c["solver"]["rho_inf"] = 0.8
    c["contact"] = {"walls": [{"name": "stop", "points": [[0.014, -1.0], [0.014, 1.0]]}]}
    c["contact"]["restitution"] = 0.3
    out = tmp_path / "disc.h5"
    r = run_case(write_case(c), out)
    assert r.returncode == 0, r.stderr
    with h5py.File(out, "r") as f:
        x = f["bodies/disc/q"][-1, 0]
        n_contacts = f["contact/contact/contacts"][:]
        gap = f["contact/contact/min_gap"][:]
    P = 2 * 64 * 0.01 * np.sin(np.pi / 64)  # the polygon's perimeter
    eps = 0.05 / 0.01 * (2 * math.pi / (50 * 1e-3)) ** 2  # the time-step rule, m' = M / R
    kc, g0 = eps * 0.01, 1e-3 * 0.01
    # 5 P 0.5 - 20 x = kc (delta - g0 / 2), x = 0.004 + delta
    delta = (5.0 * P * 0.5 - 20.0 * 0.004 + kc * g0 / 2) / (kc + 20.0)
    assert x - 0.004 == pytest.approx(delta, rel=0.02)
    # the results file's contact series: none at the start, resting on the wall at the end
    # with the overlap as its smallest gap; and their figure
    assert n_contacts[0] == 0 and np.isnan(gap[0]) and n_contacts[-1] >= 1
    assert gap[-1] == pytest.approx(0.004 - x, rel=1e-9)
    from mbs_server.plot import plot_results

    assert "disc_contacts.png" in {p.name for p in plot_results(out, tmp_path)}


def test_fibre_bounces_off_a_fixed_circle_without_gaining_energy():
    """A 2 cm fibre falls side-on at 0.2 m/s onto a fixed post (a circle, 2.5 mm): frictionless
    and elastic, it bends, bounces and leaves with the energy it came with (kinetic +
    strain, within 1e-3; measured 0.99998) and its speed nearly all in rigid motion
    (0.1998 m/s). The overlap during the impact stays below h / 2 (measured 0.13 h)."""
    from mbs_server.constraints import CoordinateConstraint

    dt = 2e-5
    s = System()
    f = s.add(fibre("f", (-0.0101, 0.0031), (0.0099, 0.0031), 10, E=1e9, velocity=(0.0, -0.2)))
    post = s.add(RigidBody2D("post", 1.0, 1e-6, (0.0, 0.0, 0.0)))
    for k in range(3):
        s.add(CoordinateConstraint(post, k, None, name=f"lock{k}"))
    c = Contact(dt=dt)
    c.add_beam(f, H)
    c.add_circle(post, 2.5e-3)
    s.add(c)
    s.assemble()
    ig = GeneralizedAlpha(s, rho_inf=1.0)
    st = ig.initialize()
    e0 = s.energy(st.q, st.v).total
    worst = 0.0
    for _ in range(1000):
        st = ig.step(dt)
        worst = min(worst, c.stats["min_gap"])
    assert c.stats["contacts"] == 0 and worst < 0
    assert s.energy(st.q, st.v).total / e0 == pytest.approx(1.0, abs=1e-3)
    assert mean_velocity(f, st.v[: f.ndof]) > 0.19
    assert -worst < 0.5 * H


def test_an_overlap_beyond_half_the_radii_is_warned_of():
    """Two fibres overlapping by 0.6 h (of r_s + r_m = h): a RuntimeWarning names the
    overlap and what to change, once."""
    a = fibre("a", (0.0, 0.0), (0.01, 0.0), 4)
    b = fibre("b", (0.0013, 0.4 * H), (0.0113, 0.4 * H), 4)
    c = Contact(dt=1e-5)
    c.add_beam(a, H)
    c.add_beam(b, H)
    qs, vs = [a.q0, b.q0], [np.zeros(a.ndof), np.zeros(b.ndof)]
    with pytest.warns(RuntimeWarning, match="exceeds 0.5 of the radii.*contact.stiffness"):
        c.forces(qs, vs, 0.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        c.forces([a.q0, b.q0 + 1e-9], vs, 0.0)  # once


def _bounce_off_square(as_wall: bool):
    """A 2 cm fibre falling off-centre at 0.2 m/s onto a 5 mm square bar: a closed wall
    polyline, or a rigid square held by three locks. The fibre's final state and E ratio."""
    from mbs_server.constraints import CoordinateConstraint

    dt, x0 = 2e-5, 0.0013
    s = System()
    f = s.add(fibre("f", (x0 - 0.0101, 0.0031), (x0 + 0.0099, 0.0031), 10, E=1e9,
                    velocity=(0.0, -0.2)))  # fmt: skip
    c = Contact(dt=dt)
    sq = 2.5e-3 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    if as_wall:
        c.add_wall(sq, closed=True, name="bar")
    else:
        bar = s.add(RigidBody2D("bar", 1.0, 1e-6, (0.0, 0.0, 0.0)))
        for k in range(3):
            s.add(CoordinateConstraint(bar, k, None, name=f"lock{k}"))
        c.add_rigid(bar, sq)
    c.add_beam(f, H)
    s.add(c)
    s.assemble()
    ig = GeneralizedAlpha(s, rho_inf=1.0)
    st = ig.initialize()
    e0 = s.energy(st.q, st.v).total
    for _ in range(400):
        st = ig.step(dt)
    assert c.stats["contacts"] == 0
    return st.q[: f.ndof], st.v[: f.ndof], s.energy(st.q, st.v).total / e0


def test_a_square_bar_as_wall_or_as_locked_rigid_body_gives_the_same_bounce():
    """Two code paths (a static wall; a rigid body's outline through its kinematics) for the
    same square: the fibre leaves with the same state (to 1e-9), spinning from the off-centre
    hit, with its energy (within 1e-3; measured 1.00015)."""
    qw, vw, ew = _bounce_off_square(True)
    qr, vr, er = _bounce_off_square(False)
    assert np.abs(qw - qr).max() <= 1e-9 * np.abs(qw).max()
    assert np.abs(vw - vr).max() <= 1e-9 * np.abs(vw).max()
    assert ew == pytest.approx(1.0, abs=1e-3)
    assert er == pytest.approx(1.0, abs=1e-3)


@pytest.mark.filterwarnings("ignore:contact 'contact'.*exceeds:RuntimeWarning")  # deep on purpose
def test_newton_matrix_takes_the_contact_triplets_as_the_blocks_give_them():
    """The Newton matrix reads the contact's tangents as triplets (no per-body-pair blocks):
    placed in the system's coordinates they equal the blocks of :meth:`Contact.tangents`."""
    from mbs_server.assembly import element_triplets

    rng = np.random.default_rng(5)
    s = System()
    ground = s.add(RigidBody2D("ground_block", 1.0, 1e-3, (0.02, -0.0104, 0.1)))
    a = s.add(fibre("a", (0.0, 0.0), (0.05, 0.0), 4, E=1e7))
    b = s.add(fibre("b", (0.0013, 0.9e-3), (0.0513, 0.9e-3), 5, E=1e7))
    c = Contact(restitution=0.5, friction=0.3, friction_velocity=0.05, dt=1e-5)
    c.add_beam(b, H)  # added in another order than the system's: the offsets must map
    c.add_rigid(ground, [[-0.01, -0.01], [0.01, -0.01], [0.01, 0.01], [-0.01, 0.01]])
    c.add_beam(a, H)
    s.add(c)
    s.assemble()
    bodies = c.bodies()
    qs = [x.q0 + (1e-5 * rng.standard_normal(x.ndof) if x.ndof > 3 else 0) for x in bodies]
    vs = [0.1 * rng.standard_normal(x.ndof) for x in bodies]
    c.forces(qs, vs, 0.0)
    assert c.stats["contacts"] > 5
    n = s.n_q
    Kb, Db = np.zeros((n, n)), np.zeros((n, n))
    for i, j, k, d in c.tangents(qs, vs, 0.0):
        ri, cj = bodies[i].offset, bodies[j].offset
        k = k.toarray() if sp.issparse(k) else k
        d = d.toarray() if sp.issparse(d) else d
        Kb[ri : ri + k.shape[0], cj : cj + k.shape[1]] += k
        Db[ri : ri + d.shape[0], cj : cj + d.shape[1]] += d
    r, col, kv, dv = element_triplets(c, bodies, qs, vs, 0.0)
    Kt, Dt = np.zeros((n, n)), np.zeros((n, n))
    np.add.at(Kt, (r, col), kv)
    np.add.at(Dt, (r, col), dv)
    assert np.abs(Kb).max() > 0 and np.abs(Db).max() > 0
    np.testing.assert_allclose(Kt, Kb, rtol=0, atol=1e-12 * np.abs(Kb).max())
    np.testing.assert_allclose(Dt, Db, rtol=0, atol=1e-12 * np.abs(Db).max())
