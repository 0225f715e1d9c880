"""The fluid terms (sph_client.fluid): EOS, viscosity of eq. 6 and Morris, time step, momentum.

The viscosity is measured on a doubly periodic shear wave u = U sin(k y), whose amplitude
decays as exp(-nu k^2 t) (no walls involved).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sph_client.fluid import FluidParams, tait_pressure, time_step
from sph_client.integrator import Integrator
from sph_client.setup import lattice


def _shear_wave(viscosity: str, nres: int = 20, h_over_dx: float = 1.5, periods: float = 1.0):
    L, U, rho0, mu = 30e-6, 0.01, 1000.0, 1e-3
    dx = L / nres
    fp = FluidParams(rho0=rho0, mu=mu, c0=0.2, h=h_over_dx * dx, viscosity=viscosity)
    x = lattice((0, 0), (L, L), dx)
    k = 2 * math.pi / L
    v = np.zeros_like(x)
    v[:, 0] = U * np.sin(k * x[:, 1])
    dt, _ = time_step(fp, U)
    n = len(x)
    it = Integrator(
        fp, x, v, np.full(n, rho0), np.full(n, rho0 * dx * dx), (0, 0), (L, L), (True, True), dt
    )
    it.initialise()
    p0 = it.momentum()
    for _ in range(int(periods / (fp.nu * k * k) / dt)):
        it.step()
    o = it.ordered()
    amp = 2 * np.mean(o["v"][:, 0] * np.sin(k * o["x"][:, 1]))
    return -math.log(amp / U) / (it.t * fp.nu * k * k), p0, it


def test_tait_pressure():
    rho0, B = 1000.0, 1000.0 * 3.0**2 / 7
    assert tait_pressure(rho0, rho0, B) == 0.0
    assert tait_pressure(1.01 * rho0, rho0, B) == pytest.approx(B * (1.01**7 - 1))


@pytest.mark.slow
def test_morris_term_gives_the_viscosity_on_the_lattice():
    # lattice sum of the kernel's second moment at h = 1.5 dx: 0.9974, times the kernel's
    # smoothing of sin(k y) at 40 particles per wavelength (docs/sph.md): 0.993 measured
    ratio, _, _ = _shear_wave("morris", nres=40)
    assert ratio == pytest.approx(1.0, abs=0.01)


def test_eq6_reading_gives_the_viscosity_up_to_lattice_anisotropy():
    """Eq. 6 read as -16 mu / (rho0 (rho_i + rho_j)): the continuum limit is nu exactly; on
    a square lattice its fourth-moment sum is 0.89-0.95 of the isotropic value at h = 1.5 dx
    (as printed, rho0 (rho_i rho_j), the viscosity would be 2 / rho = 1/500 of it)."""
    ratio, _, _ = _shear_wave("monaghan", nres=40)
    assert 0.85 < ratio < 0.95  # 0.884 measured; lattice sums: 0.886-0.950 (docs/sph.md)


def test_particle_momentum_is_conserved_without_walls():
    _, p0, it = _shear_wave("morris", periods=0.2)
    scale = float(np.abs(it.v).max() * it.m.sum())
    assert np.abs(it.momentum() - p0).max() < 1e-12 * scale


def test_time_step_limits():
    p = FluidParams(rho0=1000.0, mu=1e-3, c0=3.0, h=0.75e-6, gravity=(960.0, 0.0))
    dt, lim = time_step(p, v_max=0.3)
    assert lim["acoustic"] == pytest.approx(0.25 * 0.75e-6 / 3.3)
    assert lim["viscous"] == pytest.approx(0.125 * 0.75e-6**2 / 1e-6)
    assert lim["force"] == pytest.approx(0.25 * math.sqrt(0.75e-6 / 960.0))
    assert dt == min(lim.values())
    pm = FluidParams(rho0=1000.0, mu=1e-3, c0=3.0, h=0.75e-6, viscosity="monaghan")
    assert time_step(pm)[1]["viscous"] == pytest.approx(lim["viscous"] / 3)


def test_free_surface_blob_falls_freely_and_stays_whole():
    """A particle set with empty space around it needs nothing special: at rest and
    uniform density it has no internal forces, so under gravity every particle falls with
    v = g t (continuity density does not see the missing neighbours at the free surface)."""
    from sph_client import config
    from sph_client.model import FluidModel

    fm = {
        "model": "sph",
        "dx": 1e-3,
        "c0": 2.0,
        "mu": 1e-3,
        "gravity": [0.0, -9.81],
        "domain": {"lo": [0.0, 0.0], "hi": [0.02, 0.02], "periodic": [False, False]},
    }
    it = FluidModel(config.parse(fm)).integrator
    for _ in range(300):
        it.step()
    o = it.ordered()
    assert np.allclose(o["v"][:, 1], -9.81 * it.t, rtol=1e-10)
    assert np.abs(o["v"][:, 0]).max() < 1e-12
    assert np.allclose(o["rho"], 1000.0, rtol=1e-12)


def test_a_particle_faster_than_ten_sound_speeds_stops_the_run():
    L, dx = 20e-6, 1e-6
    x = lattice((0, 0), (L, L), dx)
    n = len(x)
    fp = FluidParams(rho0=1000.0, mu=1e-3, c0=1.0, h=1.5 * dx)
    v = np.zeros_like(x)
    v[7, 0] = 11.0  # m/s: 11 c0
    it = Integrator(
        fp,
        x,
        v,
        np.full(n, 1000.0),
        np.full(n, 1000.0 * dx * dx),
        (0, 0),
        (L, L),
        (True, True),
        1e-10,
    )
    it.initialise()
    with pytest.raises(FloatingPointError, match="times the speed of sound"):
        it.step()


def _summation_density(x, m, h, L):
    """sum_j m_j W_ij of the points x (N, 2) in a periodic square of side L (brute force)."""
    from sph_client.kernels import SIGMA_2D

    d = x[:, None, :] - x[None, :, :]
    d -= L * np.round(d / L)
    q = np.hypot(d[..., 0], d[..., 1]) / h
    w = SIGMA_2D / h**2 * np.where(q < 2, (1 - q / 2) ** 4 * (1 + 2 * q), 0.0)
    return (w * m[None, :]).sum(axis=1)


def _jittered_box(p_transport: float, shear: float = 0.0):
    """A doubly periodic box of fluid on a lattice jittered by up to 0.2 dx, at rho0 (zero
    pressure); with ``shear`` a sine shear flow (m/s)."""
    L, rho0, nres = 20e-6, 1000.0, 20
    dx = L / nres
    x = lattice((0, 0), (L, L), dx)
    n = len(x)
    x = (x + np.random.default_rng(3).uniform(-0.2, 0.2, x.shape) * dx) % L
    v = np.zeros_like(x)
    v[:, 0] = shear * np.sin(2 * math.pi * x[:, 1] / L)
    fp = FluidParams(rho0=rho0, mu=1e-3, c0=3.0, h=1.5 * dx, p_transport=p_transport)
    dt, _ = time_step(fp, 0.3)
    m = np.full(n, rho0 * dx * dx)
    it = Integrator(fp, x, v, np.full(n, rho0), m, (0, 0), (L, L), (True, True), dt)
    it.initialise()
    return it, L


def test_transport_velocity_evens_out_a_jittered_lattice_and_the_density_follows():
    """Adami, Hu & Adams (2013): the transport pressure moves the particles towards an even
    spacing; without it a fluid at rest on the jittered lattice, at rho0, stays exactly as it
    is. The particles carry their mass with the transport velocity, so the change of their
    (continuity) density follows that of the summation density of the arrangement, and the
    pressure that builds up stops the shift where it balances p_t (here, with p_t = 0.44
    rho0 c0^2, after evening out a fifth of the spread)."""
    it, L = _jittered_box(4000.0)
    s0 = np.empty(it.n)
    s0[it.ids] = _summation_density(it.x.T, it.m, it.fluid.h, L)  # by particle id
    for _ in range(500):
        it.step()
    s1 = _summation_density(it.x.T, it.m, it.fluid.h, L)
    assert s1.std() < 0.9 * s0.std(), (s0.std(), s1.std())  # 0.81 measured
    change = s1 - s0[it.ids]
    miss = (it.rho - 1000.0) - change
    assert np.sqrt(np.mean(miss**2)) < 0.1 * np.sqrt(np.mean(change**2))
    # without it nothing moves at all
    it0, _ = _jittered_box(0.0)
    x0 = it0.ordered()["x"]
    for _ in range(50):
        it0.step()
    np.testing.assert_array_equal(it0.ordered()["x"], x0)
    assert np.all(it0.v == 0.0)


def test_step_end_state_is_recovered_after_the_first_part_with_the_transport_velocity():
    it, L = _jittered_box(450.0, shear=0.2)
    for _ in range(5):
        it.step()
    before = it.completed_state()
    it.first_half()
    after = it.completed_state()
    ob, oa = np.argsort(before["ids"]), np.argsort(after["ids"])
    for k in ("x", "v", "a", "gs"):
        np.testing.assert_allclose(
            after[k][:, oa], before[k][:, ob], rtol=1e-9, atol=1e-12 * np.abs(before[k]).max()
        )
    np.testing.assert_allclose(after["rho"][oa], before["rho"][ob], rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("viscosity", ["morris", "monaghan"])
def test_fused_shift_sums_equal_the_separate_pass_with_dummy_walls(viscosity):
    """The rates pass computes the transport velocity's sums S_i = sum_j m_j grad_i W_ij and
    the continuity equation's share of the shift (fluid_rates with dvs and gs); they equal,
    to round-off, the separate pass they replaced (fluid.shift_sums after the plain rates),
    the dummy walls' shares added on top in both. A channel with dummy-particle walls, its
    lattice jittered by up to 0.2 dx, a few steps in (so that the shift velocity of the last
    drift is not zero): the integrator's own evaluation against the two passes by hand."""
    from sph_client import config
    from sph_client.model import FluidModel
    from sph_client.rates import fluid_rates, shift_sums
    from sph_client.validation import channel_map

    fm = channel_map(
        16, wall_model="dummy", p_transport=4000.0, viscosity=viscosity, length_dx=13
    )  # 13 columns: cells with odd counts too
    dx = fm["dx"]
    it = FluidModel(config.parse(fm)).integrator
    rng = np.random.default_rng(5)
    it.x += rng.uniform(-0.2, 0.2, it.x.shape) * dx
    it.initialise()
    for _ in range(3):
        it.step()
    it.first_half()  # the fused pass at r_{n+1}, then the wall dummies
    assert np.abs(it.dvs).max() > 0.0 and np.abs(it.gs).max() > 0.0
    f = it.fluid
    n = it.n
    a, drho, gs, fw = np.zeros((2, n)), np.zeros(n), np.zeros((2, n)), np.zeros((2, n))
    fluid_rates(
        it.x,
        it.vp,
        it.rhop,
        it.irhop,
        it.pr2,
        it.m,
        f.h,
        it._cv,
        it._eta2,
        it._morris,
        f.gravity[0],
        f.gravity[1],
        a,
        drho,
        *it.cells.args(),
    )
    shift_sums(it.x, it.m, f.h, it.dvs, gs, drho, *it.cells.args())
    if it.walls is not None:  # the walls' repulsion (no penetration)
        it.walls.apply(it.x, it.vp, it.cells, fw)
    it.wall_dummies.apply(it.x, it.vp, it.rhop, it.pr2, it.m, it.cells, fw, drho, gs, it.dvs)
    # the scales of the sums' terms: S ~ rho0 / h, its continuity share ~ rho0 |v| / h
    s_scale = f.rho0 / f.h
    v_scale = float(np.abs(it.vp).max() + np.abs(it.dvs).max())
    np.testing.assert_allclose(it.a, a, rtol=0, atol=1e-12 * np.abs(a).max())
    np.testing.assert_allclose(it.gs, gs, rtol=0, atol=1e-12 * s_scale)
    np.testing.assert_allclose(it.drho, drho, rtol=0, atol=1e-12 * s_scale * v_scale)
    np.testing.assert_array_equal(it.fw, fw)
    # the shift's share of the continuity equation is far above that round-off
    plain = np.zeros(n)
    fluid_rates(
        it.x,
        it.vp,
        it.rhop,
        it.irhop,
        it.pr2,
        it.m,
        f.h,
        it._cv,
        it._eta2,
        it._morris,
        f.gravity[0],
        f.gravity[1],
        a,
        plain,
        *it.cells.args(),
    )
    it.wall_dummies.apply(
        it.x,
        it.vp,
        it.rhop,
        it.pr2,
        it.m,
        it.cells,
        np.zeros((2, n)),
        plain,
        np.zeros((2, n)),
        it.dvs,
    )
    assert np.abs(drho - plain).max() > 1e6 * 1e-12 * s_scale * v_scale


def test_cell_list_split_follows_h_over_dx_and_leaves_the_rates(monkeypatch):
    """One cell per support below h = sqrt(2) dx, two from there (integrator.cell_split); the
    rates and shift sums of a jittered periodic box at h = 1.3 dx do not depend on it beyond
    round-off (the candidates come in another order)."""
    from sph_client import integrator

    assert integrator.cell_split(1.3, 1.0) == 1
    assert integrator.cell_split(1.5, 1.0) == 2
    L, rho0, nres = 20e-6, 1000.0, 20
    dx = L / nres
    x = lattice((0, 0), (L, L), dx)
    n = len(x)
    rng = np.random.default_rng(7)
    x = (x + rng.uniform(-0.2, 0.2, x.shape) * dx) % L
    v = rng.normal(0.0, 0.05, x.shape)
    rho = rho0 * (1.0 + 0.002 * rng.standard_normal(n))
    fp = FluidParams(rho0=rho0, mu=1e-3, c0=3.0, h=1.3 * dx, p_transport=4000.0)
    out = {}
    for split in (None, 2):
        monkeypatch.setattr(integrator, "CELL_SPLIT", split)
        it = Integrator(
            fp,
            x,
            v,
            rho,
            np.full(n, rho0 * dx * dx),
            (0, 0),
            (L, L),
            (True, True),
            time_step(fp, 0.3)[0],
        )
        it.initialise()
        it.step()
        it.first_half()
        inv = np.argsort(it.ids)
        out[it.cells.split] = {k: getattr(it, k)[..., inv] for k in ("x", "a", "drho", "gs")}
    assert set(out) == {1, 2}
    for k in ("x", "a", "drho", "gs"):
        ref = out[2][k]
        np.testing.assert_allclose(out[1][k], ref, rtol=0, atol=1e-12 * np.abs(ref).max())
