"""Implicit generalized-alpha integration of the index-3 DAE (Arnold & Brüls 2007).

    M q'' + C_q^T lambda = Q(q, q', t),      C(q, t) = 0

Arnold, M. and Brüls, O. (2007), "Convergence of the generalized-alpha scheme for constrained
mechanical systems", Multibody System Dynamics 18, 185-202. With the acceleration-like
variable a:

    (1 - alpha_m) a_{n+1} + alpha_m a_n = (1 - alpha_f) q''_{n+1} + alpha_f q''_n
    q_{n+1} = q_n + h v_n + h^2 (1/2 - beta) a_n + h^2 beta a_{n+1}
    v_{n+1} = v_n + h (1 - gamma) a_n + h gamma a_{n+1}

and the equations of motion and the position constraints enforced at t_{n+1}. Parameters from
the spectral radius at infinity rho_inf (Chung & Hulbert 1993):

    alpha_m = (2 rho - 1) / (rho + 1),  alpha_f = rho / (rho + 1),
    gamma = 1/2 + alpha_f - alpha_m,    beta = (gamma + 1/2)^2 / 4.

``formulation="index2-stabilized"`` adds the velocity constraints C_q v + C_t = 0 with a
position correction q_{n+1} += C_q^T nu (Gear, Gupta & Leimkuhler 1985; for generalized-alpha:
Arnold, Brüls & Cardona 2016, "Improved stability and transient behavior of generalized-alpha
time integrators for constrained flexible systems", ECCOMAS/IMSD). The pure index-3 scheme with
rho_inf = 1 (the trapezoidal rule) is unstable in the multipliers (Cardona & Géradin 1989); the
stabilized formulation is stable there too.

The correction here points along the mean of the constraint gradients at both ends of the step,
q_{n+1} += (C_q(q_n) + C_q(q_{n+1}))^T nu / 2, rather than along C_q(q_{n+1}) alone. At
rho_inf = 1 (alpha_m = alpha_f, so a = q'') the step is then symmetric: the step with -h from
the new state returns the old one. A correction along C_q(q_{n+1}) alone is not, and it drains
energy steadily, by a relative 2.8e-3 over 100 pendulum periods at h = T/100
(docs/validation-mbs.md). Symmetric (reversible) methods keep the energy error of integrable
reversible systems bounded, without drift (Hairer 2000, "Symmetric projection methods for
differential equations on manifolds", BIT 40, 726-734; Hairer, Lubich & Wanner, "Geometric
Numerical Integration", 2nd ed. 2006, sections V.4.1 and XI). The new state still satisfies
C = 0 and C_q v + C_t = 0, and the order stays two for any rho_inf (docs/validation-mbs.md).

Newton's method solves for (q''_{n+1}, lambda_{n+1}) with the iteration matrix

    [ M + c_q (K + K_c) + c_v D    s C_q^T ] [ dq''   ]     [ R            ]
    [ s C_q                        0       ] [ dmu    ] = - [ s C / c_q    ],   dlambda = s dmu

(c_q = h^2 beta c_a, c_v = h gamma c_a, c_a = (1 - alpha_f)/(1 - alpha_m), K = -dQ/dq,
D = -dQ/dq', K_c = d(C_q^T lambda)/dq); the constraint rows are scaled by s / c_q with s the
mean mass so that both blocks have the same magnitude (Bottasso, Bauchau & Cardona 2007).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from .assembly import matvec, maxabs, rmatvec
from .system import System


class ConvergenceError(RuntimeError):
    """Newton iterations of a step did not converge; the message names step, time, residual."""


class DivergenceError(ConvergenceError):
    """The state of a step is not finite, or beyond its :class:`Bounds`: the message names
    the step, the time, the body, the coordinate and its value."""


#: a runaway state: a coordinate or velocity this many times beyond the case's scales
#: (:func:`runaway_bounds`)
RUNAWAY_FACTOR = 1e6


@dataclass
class Bounds:
    """Largest |q_i| and |q'_i| of a sane state, per coordinate, and how they were derived."""

    q: np.ndarray
    v: np.ndarray
    why: str = ""


def runaway_bounds(
    system: System,
    length: float,
    speed: float,
    angle: float,
    rate: float,
    factor: float = RUNAWAY_FACTOR,
) -> Bounds:
    """:class:`Bounds` from a case's scales: ``factor`` times ``length`` (m) and ``speed``
    (m/s) for the coordinates that translate a body (positions), ``angle`` (rad, or the
    dimensionless slopes of a beam) and ``rate`` (1/s) for the others."""
    if not system.assembled:
        system.assemble()
    qb, vb = np.empty(system.n_q), np.empty(system.n_q)
    for b in system.bodies:
        sl = slice(b.offset, b.offset + b.ndof)
        pos = (b.translation((1.0, 0.0)) != 0) | (b.translation((0.0, 1.0)) != 0)
        qb[sl] = np.where(pos, length, angle) * factor
        vb[sl] = np.where(pos, speed, rate) * factor
    times = (
        f"10^{round(math.log10(factor))}"
        if factor > 0 and math.log10(factor).is_integer()
        else f"{factor:g}"
    )
    return Bounds(
        qb,
        vb,
        f"{times} times the case's scales: {length:.3g} m, "
        f"{speed:.3g} m/s, {angle:.3g} rad, {rate:.3g} rad/s",
    )


def coordinate_name(body, k: int) -> tuple[str, bool]:
    """(name, is a position) of coordinate ``k`` of ``body``: x, y, theta for a rigid body;
    'node 3 x', 'node 3 x\'' (a beam's slope) for a flexible one."""
    tx = body.translation((1.0, 0.0))
    ty = body.translation((0.0, 1.0))
    if body.ndof == 3 and np.count_nonzero(tx) == 1 and tx[0] and ty[1]:
        return ("x", "y", "theta")[k], k < 2
    per = max(1, body.ndof // max(1, np.count_nonzero(tx)))
    node, j = divmod(k, per)
    if tx[k]:
        return f"node {node} x", True
    if ty[k]:
        return f"node {node} y", True
    return f"node {node} {'xy'[(j - 2) % 2]}'" if per == 4 else f"node {node} q{j}", False


@dataclass
class AlphaParameters:
    alpha_m: float
    alpha_f: float
    gamma: float
    beta: float

    @classmethod
    def from_rho(cls, rho_inf: float) -> AlphaParameters:
        if not 0.0 <= rho_inf <= 1.0:
            raise ValueError(f"rho_inf must lie in [0, 1], got {rho_inf}")
        am = (2 * rho_inf - 1) / (rho_inf + 1)
        af = rho_inf / (rho_inf + 1)
        g = 0.5 + af - am
        return cls(am, af, g, 0.25 * (g + 0.5) ** 2)


@dataclass
class State:
    t: float
    q: np.ndarray
    v: np.ndarray
    qdd: np.ndarray  # true acceleration q''
    a: np.ndarray  # generalized-alpha acceleration variable
    lam: np.ndarray  # Lagrange multipliers (constraint reactions)


class GeneralizedAlpha:
    """Integrator of a :class:`~mbs_server.system.System`.

    Parameters
    ----------
    rho_inf : spectral radius at infinity (1: no numerical damping; default 0.9)
    rtol : relative tolerance on the residual of the equations of motion
    ctol : absolute tolerance on the position constraints (m or rad)
    max_iter : Newton iterations per step before :class:`ConvergenceError`
    """

    FORMULATIONS = ("index3", "index2-stabilized")

    def __init__(
        self,
        system: System,
        rho_inf: float = 0.9,
        rtol: float = 1e-10,
        ctol: float = 1e-13,
        max_iter: int = 25,
        formulation: str = "index3",
    ):
        if not system.assembled:
            system.assemble()
        if formulation not in self.FORMULATIONS:
            raise ValueError(f"formulation must be one of {self.FORMULATIONS}, got {formulation!r}")
        self.ggl = formulation == "index2-stabilized"
        self.sys = system
        self.p = AlphaParameters.from_rho(rho_inf)
        self.rtol, self.ctol, self.max_iter = rtol, ctol, max_iter
        diag = system.M.diagonal()
        self.scale = float(np.mean(diag[diag > 0])) if np.any(diag > 0) else 1.0
        self.state: State | None = None
        self.steps = 0
        self.newton_iterations = 0
        #: Newton first iterates with the last factorised iteration matrix (chord
        #: iterations: back-substitutions only) and goes back to full Newton when that stops
        #: contracting (see :meth:`_step`); the case's ``solver.matrix_reuse`` (the driver
        #: sets it). Only factors that the solver keeps are reused (SuperLU's: plane stress)
        self.reuse_matrix = False
        self.chord_iterations = 0  #: Newton iterations made with a reused matrix
        #: the sane states (:func:`runaway_bounds`); None: only non-finite ones are refused
        self.bounds: Bounds | None = None

    # -- initial conditions -------------------------------------------------------------------
    def initialize(self, t0: float = 0.0, q0=None, v0=None) -> State:
        """Consistent initial accelerations and multipliers from the index-1 system."""
        s = self.sys
        q = s.q0() if q0 is None else np.array(q0, float)
        v = s.v0() if v0 is None else np.array(v0, float)
        C = s.constraint_residual(q, t0)
        if s.n_c and np.max(np.abs(C)) > 1e-9:
            worst = int(np.argmax(np.abs(C)))
            name = next(c.name for c in s.constraints if c.row <= worst < c.row + c.neq)
            raise ValueError(
                f"initial state violates constraint '{name}' by {np.max(np.abs(C)):.3e}"
            )
        Q = s.forces(q, v, t0)
        if not np.all(np.isfinite(Q)):
            self._non_finite_forces(
                Q,
                f"the initial state at t = {t0:.6e} s",
                "the state or a force element is not finite",
            )
        Cq = s.constraint_jacobian(q, t0)
        rhs = np.concatenate([Q, s.constraint_accel_rhs(q, v, t0)])
        sol = _solve(s, [[s.M, Cq.T], [Cq, None]], rhs) if len(rhs) else np.zeros(0)
        qdd, lam = sol[: s.n_q], sol[s.n_q :]
        self.state = State(t0, q, v, qdd.copy(), qdd.copy(), lam)
        return self.state

    # -- one step -----------------------------------------------------------------------------
    def step(self, h: float) -> State:
        """Advance by h (s); returns the new state (also kept as ``self.state``).

        A state that is not finite or leaves :attr:`bounds` raises :class:`DivergenceError`
        at that step, ``self.state`` left at the last good one; numpy's floating-point
        warnings are silenced here (the check reports instead)."""
        with np.errstate(all="ignore"):
            new = self._step(h)
            self._guard(new)
        self.state = new
        self.steps += 1
        return new

    def _guard(self, st: State) -> None:
        """DivergenceError naming the first coordinate of ``st`` that is not finite or beyond
        :attr:`bounds`."""
        s, b = self.sys, self.bounds
        if b is None:  # the sane path in one pass per array: NaN and inf fail <= too
            if math.isfinite(maxabs(st.q)) and math.isfinite(maxabs(st.v)):
                return
        elif (np.abs(st.q) <= b.q).all() and (np.abs(st.v) <= b.v).all():
            return
        for what, x, lim, unit in (
            ("", st.q, None if b is None else b.q, ("m", "rad")),
            ("velocity of ", st.v, None if b is None else b.v, ("m/s", "rad/s")),
        ):
            bad = ~np.isfinite(x) if lim is None else ~(np.abs(x) <= lim)
            if not bad.any():
                continue
            i = int(np.flatnonzero(bad)[0])
            body = next(y for y in s.bodies if y.offset <= i < y.offset + y.ndof)
            name, pos = coordinate_name(body, i - body.offset)
            u = unit[0] if pos else unit[1]
            where = f"step {self.steps + 1} at t = {st.t:.6e} s"
            if not np.isfinite(x[i]):
                raise DivergenceError(
                    f"{where}: the state is not finite: body '{body.name}' "
                    f"{what}{name} = {x[i]} (the run diverged)"
                )
            raise DivergenceError(
                f"{where}: the state runs away: body '{body.name}' {what}{name} = "
                f"{x[i]:.3e} {u}, beyond {lim[i]:.3e} {u} ({b.why}); the run diverged: a "
                "coupling step too large for the forces (try a smaller time.dt, or "
                "solver.coupling: linearized)"
            )

    def _step(self, h: float) -> State:
        st, s, p = self.state, self.sys, self.p
        if s.dense and not (self.ggl and s.n_c):
            return self._step_dense(h)
        t1 = st.t + h
        ca = (1 - p.alpha_f) / (1 - p.alpha_m)
        cq, cv = h * h * p.beta * ca, h * p.gamma * ca
        a_base = (p.alpha_f * st.qdd - p.alpha_m * st.a) / (1 - p.alpha_m)
        q_base = st.q + h * st.v + h * h * (0.5 - p.beta) * st.a
        v_base = st.v + h * (1 - p.gamma) * st.a
        x = st.qdd.copy()
        lam = st.lam.copy()
        nu = np.zeros(s.n_c)  # position correction (stabilized index 2 only)
        corr = np.zeros(s.n_q)
        sc = self.scale
        # the correction's direction is the mean of C_q at both ends of the step, which makes
        # the step symmetric (time-reversible) at rho_inf = 1: see the module docstring
        Cq0 = s.constraint_jacobian(st.q, st.t) if self.ggl and s.n_c else None
        dq_small = False  # the last update moved q by round-off only
        # with reuse_matrix: the last factorised matrix while the residual falls at least
        # CHORD_RATE per iteration (the loads changed a little: it is nearly this step's)
        chord = self.reuse_matrix and not (self.ggl and s.n_c)
        res_prev = math.inf
        for it in range(1, self.max_iter + 1):
            a1 = a_base + ca * x
            q1 = q_base + h * h * p.beta * a1 + corr
            v1 = v_base + h * p.gamma * a1
            Q = s.forces(q1, v1, t1)
            qmax = maxabs(Q)
            if not math.isfinite(qmax):
                self._non_finite_forces(
                    Q,
                    f"step {self.steps + 1} at t = {t1:.6e} s",
                    f"Newton iteration {it}; the run diverged",
                )
            Cq = s.constraint_jacobian(q1, t1)
            Mx = matvec(s.M, x)
            CtL = rmatvec(Cq, lam) if s.n_c else 0.0
            R = Mx + CtL - Q
            C = s.constraint_residual(q1, t1)
            ref = max(qmax, maxabs(Mx), maxabs(CtL) if s.n_c else 0.0, 1e-300)
            res = maxabs(R) / ref
            cres = maxabs(C)
            if self.ggl and s.n_c:
                G = Cq @ v1 + s.constraint_dt(q1, t1)  # velocity constraints
                vres = float(np.max(np.abs(G))) * h  # as a position error over one step
            else:
                vres = 0.0
            if (
                it > 1
                and (res <= self.rtol or dq_small)
                and cres <= self.ctol
                and vres <= self.ctol
            ):
                break
            nm = None if self.ggl and s.n_c else s.newton_matrix()
            if chord and res > CHORD_RATE * res_prev:
                chord = False  # not contracting fast enough: full Newton from here
            res_prev = res
            if chord:
                rhs = -np.concatenate([R, sc * C / cq]) if s.n_c else -R
                dx = nm.solve_again(rhs)
                if dx is not None and math.isfinite(maxabs(dx)):
                    self.chord_iterations += 1
                    self.newton_iterations += 1
                    x, lam, dq_small = self._newton_update(x, lam, dx, cq, q1, sc)
                    continue
                chord = False
            if nm is not None:  # the fixed pattern: values only
                nm.assemble(q1, v1, t1, lam, Cq, 1.0, cq, cv, cq, cv, cq, sc)
                rhs = -np.concatenate([R, sc * C / cq]) if s.n_c else -R
            else:
                K, D = s.force_tangents(q1, v1, t1)
                Kt = K + s.constraint_hessian(q1, t1, lam)
                S = s.M + cq * Kt + cv * D
                Cs = 0.5 * (Cq0 + Cq)
                blocks = [
                    [S, sc * Cq.T, cq * (Kt @ Cs.T)],
                    [sc * Cq, None, sc * (Cq @ Cs.T)],
                    [sc * Cq, None, None],
                ]
                rhs = -np.concatenate([R, sc * C / cq, sc * G / cv])
            try:
                dx = nm.solve(rhs) if nm is not None else _solve(s, blocks, rhs)
            except (RuntimeError, np.linalg.LinAlgError) as exc:  # singular matrix
                raise ConvergenceError(
                    f"step {self.steps + 1} at t = {t1:.6e} s: iteration matrix is singular ({exc})"
                ) from None
            if not math.isfinite(maxabs(dx)):
                raise ConvergenceError(
                    f"step {self.steps + 1} at t = {t1:.6e} s: iteration "
                    "matrix is singular (non-finite update)"
                )
            x, lam, dq_small = self._newton_update(x, lam, dx, cq, q1, sc)
            if self.ggl and s.n_c:
                nu += cq * dx[s.n_q + s.n_c :]
                corr = Cs.T @ nu
            self.newton_iterations += 1
        else:
            raise ConvergenceError(
                f"Newton did not converge in step {self.steps + 1} at t = {t1:.6e} s after "
                f"{self.max_iter} iterations: relative residual {res:.3e} (tol {self.rtol:g}), "
                f"constraint residual {cres:.3e} (tol {self.ctol:g})"
            )
        a1 = a_base + ca * x
        return State(t1, q_base + h * h * p.beta * a1 + corr, v_base + h * p.gamma * a1, x, a1, lam)

    def forget_matrix(self) -> None:
        """Drop the kept factors of the iteration matrix: the next step starts with a fresh
        one, as a run restarted from this state does (a checkpoint's bit-for-bit resume)."""
        nm = self.sys._nm
        if nm is not None and hasattr(nm, "forget"):
            nm.forget()

    def _newton_update(self, x, lam, dx, cq, q1, sc):
        """x and lambda after the Newton update dx (in place), and whether it moved q by
        round-off only: a stiff body's residual can stall above rtol at round-off of q (one
        ulp of a position changes its elastic forces by more): an update below that is
        accepted."""
        s = self.sys
        x += dx[: s.n_q]
        dq = cq * maxabs(dx[: s.n_q])
        if s.n_c:
            lam += sc * dx[s.n_q : s.n_q + s.n_c]
        return x, lam, dq <= DQ_ROUNDOFF * max(maxabs(q1), 1e-300)

    def _step_dense(self, h: float) -> State:
        """:meth:`_step` for a small (dense) system in the index-3 formulation: the same
        Newton iterations, with the residual, its norms, the right-hand side and the update
        each in one compiled loop (:func:`_dense_residual`, :func:`_dense_update`) instead
        of a dozen numpy calls on arrays of a few entries."""
        st, s, p = self.state, self.sys, self.p
        t1 = st.t + h
        ca = (1 - p.alpha_f) / (1 - p.alpha_m)
        cq, cv = h * h * p.beta * ca, h * p.gamma * ca
        hb, hg = h * h * p.beta, h * p.gamma
        base = _dense_base(st.qdd, st.a, st.q, st.v, h, p.alpha_m, p.alpha_f, p.beta, p.gamma)
        x = st.qdd.copy()
        lam = st.lam.copy()
        sc = self.scale
        nm = s.newton_matrix()
        M = s.M
        rhs = np.empty(s.n_q + s.n_c)
        dq_small = False  # the last update moved q by round-off only
        for it in range(1, self.max_iter + 1):
            _, q1, v1 = _dense_kinematics(base, x, ca, hb, hg)
            Q = s.forces(q1, v1, t1)
            Cq = s.constraint_jacobian(q1, t1) if s.n_c else _NO_CQ
            C = s.constraint_residual(q1, t1)
            qmax, ref, rmax, cres = _dense_residual(M, x, Cq, lam, Q, C, sc / cq, rhs)
            if not math.isfinite(qmax):
                self._non_finite_forces(
                    Q,
                    f"step {self.steps + 1} at t = {t1:.6e} s",
                    f"Newton iteration {it}; the run diverged",
                )
            res = rmax / max(ref, 1e-300)
            if it > 1 and (res <= self.rtol or dq_small) and cres <= self.ctol:
                break
            nm.assemble(q1, v1, t1, lam, Cq, 1.0, cq, cv, cq, cv, cq, sc)
            try:
                dx = nm.solve(rhs)
            except (RuntimeError, np.linalg.LinAlgError) as exc:  # singular matrix
                raise ConvergenceError(
                    f"step {self.steps + 1} at t = {t1:.6e} s: iteration matrix is singular ({exc})"
                ) from None
            dmax, dqmax, q1max = _dense_update(x, lam, dx, sc, q1)
            if not math.isfinite(dmax):
                raise ConvergenceError(
                    f"step {self.steps + 1} at t = {t1:.6e} s: iteration "
                    "matrix is singular (non-finite update)"
                )
            # a stiff body's residual can stall above rtol at round-off of q: see _step
            dq_small = cq * dqmax <= DQ_ROUNDOFF * max(q1max, 1e-300)
            self.newton_iterations += 1
        else:
            raise ConvergenceError(
                f"Newton did not converge in step {self.steps + 1} at t = {t1:.6e} s after "
                f"{self.max_iter} iterations: relative residual {res:.3e} (tol {self.rtol:g}), "
                f"constraint residual {cres:.3e} (tol {self.ctol:g})"
            )
        a1, q1, v1 = _dense_kinematics(base, x, ca, hb, hg)
        return State(t1, q1, v1, x, a1, lam)

    def _non_finite_forces(self, Q: np.ndarray, where: str, why: str) -> None:
        i = int(np.flatnonzero(~np.isfinite(Q))[0])
        body = next(y for y in self.sys.bodies if y.offset <= i < y.offset + y.ndof)
        name, _ = coordinate_name(body, i - body.offset)
        raise DivergenceError(
            f"{where}: the forces are not finite: body '{body.name}' {name} force = {Q[i]} ({why})"
        )


#: a Newton update that moves the coordinates by less than this, relative to their largest
#: magnitude, is at round-off: the step is accepted even if the residual stalls above rtol
DQ_ROUNDOFF = 1e-13
#: a chord iteration (:attr:`Integrator.reuse_matrix`) must cut the residual at least by this
#: factor, else the step goes on with full Newton
CHORD_RATE = 0.25


_NO_CQ = np.zeros((0, 0))


@njit(cache=True)
def _dense_base(qdd, a, q, v, h, am, af, beta, gamma):
    """The parts of a1, q1, v1 known at the start of a step (rows of a (3, n) array):
    (alpha_f q''_n - alpha_m a_n) / (1 - alpha_m), q_n + h v_n + h^2 (1/2 - beta) a_n,
    v_n + h (1 - gamma) a_n."""
    n = len(q)
    out = np.empty((3, n))
    for i in range(n):
        out[0, i] = (af * qdd[i] - am * a[i]) / (1 - am)
        out[1, i] = q[i] + h * v[i] + h * h * (0.5 - beta) * a[i]
        out[2, i] = v[i] + h * (1 - gamma) * a[i]
    return out


@njit(cache=True)
def _dense_kinematics(base, x, ca, hb, hg):
    """The rows of one (3, n) array (one array: numba boxes each array it returns at a
    cost): a1 = a_base + c_a x, q1 = q_base + h^2 beta a1, v1 = v_base + h gamma a1."""
    n = len(x)
    out = np.empty((3, n))
    for i in range(n):
        a1 = base[0, i] + ca * x[i]
        out[0, i] = a1
        out[1, i] = base[1, i] + hb * a1
        out[2, i] = base[2, i] + hg * a1
    return out


@njit(cache=True)
def _amax(m, a):
    """max(m, |a|), NaN once either is NaN."""
    a = abs(a)
    return a if (a > m or a != a or m != m) else m


@njit(cache=True)
def _dense_residual(M, x, Cq, lam, Q, C, cscale, rhs):
    """R = M x + C_q^T lam - Q into rhs[:n_q] as -R, and -cscale C into rhs[n_q:]; returns
    (max |Q|, the residual's reference max(|Q|, |M x|, |C_q^T lam|), max |R|, max |C|),
    NaN where an entry is NaN."""
    n, nc = len(x), len(lam)
    qmax = mxmax = clmax = rmax = cmax = 0.0
    for i in range(n):
        mx = 0.0
        for j in range(n):
            mx += M[i, j] * x[j]
        cl = 0.0
        for k in range(nc):
            cl += Cq[k, i] * lam[k]
        r = mx + cl - Q[i]
        rhs[i] = -r
        qmax, mxmax = _amax(qmax, Q[i]), _amax(mxmax, mx)
        clmax, rmax = _amax(clmax, cl), _amax(rmax, r)
    for k in range(nc):
        rhs[n + k] = -(cscale * C[k])
        cmax = _amax(cmax, C[k])
    ref = _amax(_amax(qmax, mxmax), clmax)
    return qmax, ref, rmax, cmax


@njit(cache=True)
def _dense_update(x, lam, dx, sc, q1):
    """x += dx[:n_q], lam += sc dx[n_q:]; returns (max |dx|, max |dx[:n_q]|, max |q1|)."""
    n = len(x)
    dmax = dqmax = qmax = 0.0
    for i in range(n):
        dqmax = _amax(dqmax, dx[i])
        x[i] += dx[i]
        qmax = _amax(qmax, q1[i])
    dmax = dqmax
    for k in range(len(lam)):
        dmax = _amax(dmax, dx[n + k])
        lam[k] += sc * dx[n + k]
    return dmax, dqmax, qmax


def _solve(system, blocks, rhs) -> np.ndarray:
    """Solve the block system: LAPACK for a dense (small) system, SuperLU for a sparse one."""
    if system.dense:
        sizes_r = [next(b.shape[0] for b in row if b is not None) for row in blocks]
        sizes_c = [
            next(row[j].shape[1] for row in blocks if row[j] is not None)
            for j in range(len(blocks[0]))
        ]
        r0, c0 = [0], [0]
        for n in sizes_r:
            r0.append(r0[-1] + n)
        for n in sizes_c:
            c0.append(c0[-1] + n)
        A = np.zeros((r0[-1], c0[-1]))
        for i, row in enumerate(blocks):
            for j, b in enumerate(row):
                if b is not None:
                    A[r0[i] : r0[i + 1], c0[j] : c0[j + 1]] = b
        return np.linalg.solve(A, rhs)
    # minimum degree on A^T + A: 1.6-2.2x faster than the default COLAMD on plane-stress meshes
    # (docs/flexible.md)
    return spla.spsolve(sp.bmat(blocks, format="csc"), rhs, permc_spec="MMD_AT_PLUS_A")
