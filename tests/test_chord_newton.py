"""Implicit coupling's sub-iterations k > 1 repeat a step from the same start with other
loads; the integrator then starts Newton with the last factorised iteration matrix
(``Integrator.reuse_matrix``, a chord iteration: back-substitutions only) and falls back to
full Newton when that stops contracting. The step it takes must be the step full Newton
takes, to Newton's tolerance."""

from __future__ import annotations

import numpy as np

from mbs_server import mesh
from mbs_server.fem import GeneralizedLoad
from mbs_server.integrator import GeneralizedAlpha
from mbs_server.plane_stress import PlaneStress2D
from mbs_server.system import System

E, NU = 33000.0, 0.45


def _disc(divisions=4):
    """The free plane-stress disc of case 4 (Q9; sparse: SuperLU) with a nodal load whose
    size the test changes between the tries of a step."""
    m = mesh.disc((42.5e-6, 6.0e-6), 4.0e-6, n=divisions, element="q9")
    s = System()
    b = s.add(PlaneStress2D("cell", m, E, NU, density=1000.0))
    rng = np.random.default_rng(3)
    Q = 1e-5 * rng.standard_normal(b.ndof)  # N/m per coordinate: strains of ~1e-3
    load = s.add(GeneralizedLoad(b, Q))
    s.assemble()
    return s, b, load, Q


def test_a_repeated_step_with_the_last_matrix_equals_full_newton():
    s, b, load, Q = _disc()
    h, rtol = 6.8e-8, 1e-10
    it = GeneralizedAlpha(s, rtol=rtol)
    it.initialize()
    assert s.newton_matrix().solver.kind == "sparse"
    for _ in range(3):  # a few steps first, so that the ordering is set and factors kept
        it.step(h)
    start, steps0 = it.state, it.steps
    load.Q0 = 1.01 * Q  # the second try of the step sees other forces
    n_full = it.newton_iterations
    full = it.step(h)
    n_full = it.newton_iterations - n_full
    # again from the start: first with a fresh matrix (full Newton), then reusing it
    it.state, it.steps = start, steps0
    load.Q0 = 1.02 * Q
    ref = it.step(h)
    it.state, it.steps = start, steps0
    load.Q0 = 1.01 * Q
    it.reuse_matrix = True
    n0, c0 = it.newton_iterations, it.chord_iterations
    got = it.step(h)
    it.reuse_matrix = False
    assert it.chord_iterations - c0 >= 1  # the kept factors were used
    scale = np.max(np.abs(got.q - start.q))
    assert scale > 0
    np.testing.assert_allclose(got.q, full.q, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(got.v, full.v, rtol=0, atol=1e-8 * np.max(np.abs(full.v)))
    assert np.max(np.abs(got.q - ref.q)) > 1e3 * np.max(np.abs(got.q - full.q))
    assert it.newton_iterations - n0 <= n_full + 3


def test_a_matrix_far_off_falls_back_to_full_newton():
    """After a step with a load a thousand times smaller, the kept matrix is still the
    right one's shape but the chord iteration is slow for a much larger step: the integrator
    must still reach Newton's tolerance (by going back to full Newton)."""
    s, b, load, Q = _disc()
    h = 6.8e-8
    it = GeneralizedAlpha(s, rtol=1e-10)
    it.initialize()
    for _ in range(3):
        it.step(h)
    start, steps0 = it.state, it.steps
    load.Q0 = 1e-3 * Q
    it.step(h)
    it.state, it.steps = start, steps0
    load.Q0 = 300.0 * Q  # strains of ~0.3: far from the kept matrix's state
    it.reuse_matrix = True
    n0, c0 = it.newton_iterations, it.chord_iterations
    got = it.step(h)
    assert 1 <= it.chord_iterations - c0 < it.newton_iterations - n0  # tried, then full Newton
    # the kept factors belong to the system's Newton matrix: the reference step comes after
    it.reuse_matrix = False
    it.state, it.steps = start, steps0
    want = it.step(h)
    scale = np.max(np.abs(want.q - start.q))
    np.testing.assert_allclose(got.q, want.q, rtol=0, atol=1e-8 * scale)
