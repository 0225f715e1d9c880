"""Implicit (strong) partitioned coupling: the interface residual and its acceleration.

Within one coupling step the server and the worker are a fixed-point problem on the nodal
fluid forces f (the interface vector, ``(N, 2)`` flattened to ``2N``)::

    f  --server step-->  x, v (surface at t_{n+1})  --worker step-->  f~ = H(f)

and the step has converged when ``f~ = f``. Each sub-iteration k gives ``f~_k = H(f_k)``; an
:class:`Acceleration` proposes the next ``f_{k+1}`` from the iterates. Three are here, all
pure numpy:

* :class:`ConstantRelaxation`: f_{k+1} = f_k + omega r_k, r_k = f~_k - f_k;
* :class:`Aitken`: the same with Aitken's dynamic factor
  omega_k = -omega_{k-1} r_{k-1}.(r_k - r_{k-1}) / |r_k - r_{k-1}|^2
  (Kuettler & Wall 2008, Comput. Mech. 43, 61-72, eq. 44), omega_0 from the case each step;
* :class:`IQNILS`: interface quasi-Newton with an inverse Jacobian from a least-squares
  model (Degroote, Bathe & Vierendeels 2009, Comput. Struct. 87, 793-801): with the
  differences V = [dr_i], W = [df~_i] (newest first), c = argmin |V c + r_k| and
  f_{k+1} = f~_k + W c. The columns of the last ``reuse`` converged steps are kept (as
  preCICE's "time-windows-reused"), and a QR factorisation of V built newest first drops
  a column whose part orthogonal to the newer ones is below ``filter`` times its norm
  (preCICE's QR2 filter), so that old, nearly dependent columns never make the
  least-squares problem singular. For a linear H in n unknowns it converges in at most
  n + 1 evaluations (it is then equivalent to GMRES, Degroote et al. section 3).

:class:`Residual` holds the documented stopping rule (docs/coupling.md): both

* the force residual  |f~_k - f_k|_2 / max(|f~_k|_2, f_floor)  and
* the displacement change  |u_k - u_{k-1}|_2 / max(|u_k|_2, u_floor), u = x - x_n the
  surface nodes' displacement over the step (from the second iteration on),

below ``tol``; the floors keep a force or displacement that is zero from making the
relative measure meaningless.
"""

from __future__ import annotations

import math

import numpy as np

ACCELERATIONS = ("constant", "aitken", "iqn-ils")


class Residual:
    """The interface residual of one coupling step (see the module docstring)."""

    def __init__(self, tol: float, f_floor: float = 0.0, u_floor: float = 0.0):
        self.tol, self.f_floor, self.u_floor = float(tol), float(f_floor), float(u_floor)
        self.force = self.displacement = math.inf
        self._u_prev: np.ndarray | None = None

    def start_step(self) -> None:
        self.force = self.displacement = math.inf
        self._u_prev = None

    def update(self, f_in: np.ndarray, f_out: np.ndarray, u: np.ndarray) -> bool:
        """Measure iteration k (forces applied ``f_in``, returned ``f_out``, displacement
        ``u`` over the step); True when the step has converged."""
        r = np.ravel(f_out) - np.ravel(f_in)
        self.force = _ratio(np.linalg.norm(r), np.linalg.norm(f_out), self.f_floor)
        u = np.ravel(u)
        if self._u_prev is not None:
            du = np.linalg.norm(u - self._u_prev)
            self.displacement = _ratio(du, np.linalg.norm(u), self.u_floor)
        if self._u_prev is None:
            self._u_prev = u.copy()
        else:
            self._u_prev[...] = u
        return self.force < self.tol and self.displacement < self.tol


def _ratio(num: float, den: float, floor: float) -> float:
    d = max(den, floor)
    if d > 0:
        return float(num / d)
    return 0.0 if num == 0 else math.inf


class Acceleration:
    """Proposes the next interface forces of a coupling step from the last iterate.

    :meth:`start_step` at the start of every coupling step, :meth:`next` after every
    sub-iteration that has not converged, :meth:`end_step` once the step is accepted."""

    name = ""

    def start_step(self) -> None:
        self.k = 0

    def next(self, f_in: np.ndarray, f_out: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def end_step(self) -> None:
        """The step is accepted (what a method keeps for the next one)."""


class ConstantRelaxation(Acceleration):
    """f_{k+1} = f_k + omega (f~_k - f_k)."""

    name = "constant"

    def __init__(self, omega: float):
        self.omega = float(omega)
        self.k = 0

    def next(self, f_in, f_out):
        self.k += 1
        return f_in + self.omega * (f_out - f_in)


class Aitken(Acceleration):
    """Under-relaxation with Aitken's dynamic factor (Kuettler & Wall 2008, eq. 44): the
    secant of the residual along the last update; omega_0 of each step is the case's
    ``relaxation`` (limited to [-omega_max, omega_max] like the later ones)."""

    name = "aitken"

    def __init__(self, omega0: float, omega_max: float = 1.0e3):
        self.omega0, self.omega_max = float(omega0), float(omega_max)
        self.k = 0
        self.omega = self.omega0
        self._r_prev: np.ndarray | None = None

    def start_step(self) -> None:
        self.k = 0
        self.omega = self.omega0
        self._r_prev = None

    def next(self, f_in, f_out):
        r = np.ravel(f_out - f_in)
        if self._r_prev is not None:
            dr = r - self._r_prev
            den = float(dr @ dr)
            if den > 0:
                w = -self.omega * float(self._r_prev @ dr) / den
                self.omega = float(np.clip(w, -self.omega_max, self.omega_max))
        self._r_prev = r.copy()
        self.k += 1
        return f_in + self.omega * (f_out - f_in)


class IQNILS(Acceleration):
    """Interface quasi-Newton, inverse least squares (Degroote et al. 2009).

    ``omega0``: the relaxation of the first iteration when no column is known (the first
    step, or ``reuse`` 0); ``reuse``: converged steps whose columns are kept; ``filter``:
    the QR2 threshold (a column whose part orthogonal to the newer columns is below
    ``filter`` times its norm is dropped); ``max_columns``: at most this many columns
    (the oldest dropped first)."""

    name = "iqn-ils"

    def __init__(self, omega0: float, reuse: int = 8, filter: float = 1e-2, max_columns: int = 100):
        self.omega0, self.reuse = float(omega0), int(reuse)
        self.eps, self.max_columns = float(filter), int(max_columns)
        self.k = 0
        #: columns of past converged steps: (V, W) pairs of (m, n_i) arrays, newest first
        self._old: list[tuple[np.ndarray, np.ndarray]] = []
        self._V: list[np.ndarray] = []  # this step's columns, oldest first
        self._W: list[np.ndarray] = []
        self._r_prev = self._ft_prev = None
        #: columns used by the last update, and dropped by its filter
        self.columns = self.filtered = 0

    def start_step(self) -> None:
        self.k = 0
        self._V, self._W = [], []
        self._r_prev = self._ft_prev = None

    def end_step(self) -> None:
        if self.reuse > 0 and self._V:
            self._old.insert(0, (np.array(self._V[::-1]).T, np.array(self._W[::-1]).T))
            del self._old[self.reuse :]

    def next(self, f_in, f_out):
        shape = np.shape(f_in)
        ft = np.ravel(f_out).astype(float)
        r = ft - np.ravel(f_in)
        if self._r_prev is not None:
            self._V.append(r - self._r_prev)
            self._W.append(ft - self._ft_prev)
        self._r_prev, self._ft_prev = r.copy(), ft.copy()
        self.k += 1
        V, W = self._matrices(len(r))
        if V.shape[1] == 0:
            self.columns = self.filtered = 0
            return np.reshape(np.ravel(f_in) + self.omega0 * r, shape)
        Q, R, keep = qr_filtered(V, self.eps)
        self.columns, self.filtered = len(keep), V.shape[1] - len(keep)
        if not keep:
            return np.reshape(np.ravel(f_in) + self.omega0 * r, shape)
        c = np.linalg.solve(R, -(Q.T @ r))  # min |V c + r| (R upper triangular, well posed)
        return np.reshape(ft + W[:, keep] @ c, shape)

    def _matrices(self, m: int) -> tuple[np.ndarray, np.ndarray]:
        """V and W, newest column first: this step's, then the kept steps' (newest first),
        at most ``max_columns``."""
        Vs = [np.array(self._V[::-1]).T] if self._V else []
        Ws = [np.array(self._W[::-1]).T] if self._W else []
        for V, W in self._old:
            if V.shape[0] == m:
                Vs.append(V)
                Ws.append(W)
        if not Vs:
            return np.zeros((m, 0)), np.zeros((m, 0))
        V, W = np.hstack(Vs), np.hstack(Ws)
        return V[:, : self.max_columns], W[:, : self.max_columns]


def qr_filtered(V: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """A thin QR factorisation of the columns of V (in their order, newest first) by modified
    Gram-Schmidt, leaving out each column whose part orthogonal to the columns before it is
    below ``eps`` times its norm (preCICE's QR2 filter): (Q (m, p), R (p, p), kept column
    indices). Re-orthogonalised once, so Q stays orthonormal to round-off."""
    m, n = V.shape
    Q = np.zeros((m, n))
    R = np.zeros((n, n))
    keep: list[int] = []
    for j in range(n):
        v = V[:, j].astype(float)
        norm = float(np.linalg.norm(v))
        if norm == 0:
            continue
        p = len(keep)
        coef = np.zeros(p)
        for _ in range(2):  # classical Gram-Schmidt, twice
            c = Q[:, :p].T @ v
            v = v - Q[:, :p] @ c
            coef += c
        rho = float(np.linalg.norm(v))
        if rho < eps * norm:
            continue
        Q[:, p] = v / rho
        R[:p, p] = coef
        R[p, p] = rho
        keep.append(j)
    p = len(keep)
    return Q[:, :p], R[:p, :p], keep


def make_acceleration(cfg: dict) -> Acceleration:
    """The acceleration of the case's ``solver.implicit`` map (keys as in
    :mod:`mbs_server.case_schema`)."""
    kind = cfg["acceleration"]
    if kind == "constant":
        return ConstantRelaxation(cfg["relaxation"])
    if kind == "aitken":
        return Aitken(cfg["relaxation"])
    if kind == "iqn-ils":
        return IQNILS(cfg["relaxation"], reuse=cfg["reuse"], filter=cfg["filter"])
    raise ValueError(f"solver.implicit.acceleration must be one of {ACCELERATIONS}, got {kind!r}")


def fixed_point(
    H, x0: np.ndarray, acc: Acceleration, tol: float, max_iter: int
) -> tuple[np.ndarray, int, float]:
    """Solve x = H(x) from ``x0`` with ``acc``: (the last H(x), evaluations, relative residual).
    A plain loop for the unit tests and the benchmark (the coupled driver has its own, with
    the two solvers in it)."""
    acc.start_step()
    x = np.array(x0, float)
    res = math.inf
    for k in range(1, max_iter + 1):
        y = H(x)
        res = _ratio(np.linalg.norm(y - x), np.linalg.norm(y), 0.0)
        if res < tol:
            acc.end_step()
            return y, k, res
        x = acc.next(x, y)
    acc.end_step()
    return y, max_iter, res
