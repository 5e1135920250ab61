"""Dynamic Movement Primitives: fit, roll out, sensitivities.

Notation (used by every module of cdmp)::

    tau * ds/dt = -alpha_s * s                                   canonical system, s(0) = 1
    tau * dz/dt = alpha_z * (beta_z * (g - y) - z) + f(s)        transformation system
    tau * dy/dt = z
    f(s)        = s * sum_i psi_i(s) w_i / sum_i psi_i(s)         forcing term
    psi_i(s)    = exp(-h_i * (s - c_i)**2)                       basis functions

``t`` time, ``tau`` temporal scale, ``s`` phase, ``y`` position (d,), ``z = tau * dy/dt``
scaled velocity, ``y0`` start, ``g`` goal, ``w`` weights of shape (n_basis, d), ``c`` centres and
``h`` widths of shape (n_basis,). The factor ``s`` in ``f`` (absent in the CDMP paper) makes ``f``
vanish as ``s -> 0``, so the motion converges to ``g``. The weights are the *effective* weights:
no spatial scaling such as ``(g - y0)`` multiplies ``f``, so a weight matrix alone, with the other
fields, re-simulates the motion.

The transformation system is linear in ``(y - g, z)`` with a known input ``f(s(t))``. It is
integrated with the classical Runge-Kutta scheme (RK4); because the system is linear and
time-invariant, one RK4 step is the affine map ``x+ = M x + u_k``, and the whole roll-out is a
second-order linear recurrence, evaluated as two first-order ones, each a cumulative sum (exactly
RK4, in C through NumPy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ._cache import RecentCache, enabled, mapped
from .errors import FieldError

CHUNK_EXPONENT = 300.0
"""A first-order recurrence ``y_k = lam y_(k-1) + v_k`` is summed in chunks over which
``|lam|^-j`` stays below ``e^300``, far from overflow."""

DEFAULT_ALPHA_S = 4.0
"""Default canonical decay: ``s(tau) = exp(-4) ~ 0.018``, so the forcing term is almost off at
``t = tau`` and below ``6e-6`` of its weights at ``t = 3 tau``."""

MAX_RATE = 500.0
"""Largest rate of the transformation system, ``tau`` times the largest ``|eigenvalue|`` of
``[[0, 1], [-alpha_z beta_z, -alpha_z]] / tau`` (12.5 with the default gains): RK4 steps of
``tau / 1000`` (the solvers' dense check; the certificate's are half as long) then advance its
fastest mode by at most half its time constant, well inside RK4's stability limit of 2.8. Faster
gains make the roll-outs inaccurate, then diverge (``alpha_z = 1e4`` overflows to NaN)."""
MIN_GAIN = 1e-9
"""Smallest ``alpha_z``, ``beta_z`` and ``alpha_s``: a slower mode changes by less than 3e-9 of itself
over the certified ``3 tau``, and the certificate's Lyapunov bound after it rests on a nearly
singular linear system (singular once ``alpha_z beta_z`` underflows, as ``1e-300`` does)."""
MAX_ALPHA_S = 36.0
"""Largest canonical decay: the last basis centre is ``s(tau) = exp(-alpha_s)``, and exp(-36) =
2.3e-16 is double precision's resolution: beyond it the last centres and their widths (one over
the squared gap to the next centre) are rounding noise, then overflow."""
TAU_RANGE = (1e-6, 1e6)
"""Accepted ``tau`` (s), a microsecond to 11 days. Within it, with coordinates and obstacle speeds
of at most 1e9 and gains of at most :data:`MAX_RATE`, every time, velocity (``<= 5e17``),
acceleration (``<= 2.5e26``) and their squares stay far inside double range; ``tau = 1e300``
overflows ``tau**2``, ``tau = 1e-300`` its inverse."""
MIN_SAMPLE_GAP = 1e-9
"""Smallest gap between demonstration samples, relative to its duration: the fit differentiates
twice by finite differences, and a closer pair's time difference carries so few digits that its
velocity and acceleration are rounding noise (or overflow)."""


def _rate(alpha_z, beta_z):
    """``tau`` times the fastest eigenvalue magnitude of the transformation system."""
    half, stiffness = alpha_z / 2.0, alpha_z * beta_z  # products overflow to inf, never raise
    if half * half > stiffness:  # overdamped: two real eigenvalues, the faster one
        return half + math.sqrt(half * half - stiffness)
    return math.sqrt(stiffness)


def _check_tau(tau, what):
    lo, hi = TAU_RANGE
    if not lo <= tau <= hi:
        raise FieldError(what, f"must be from {lo:g} to {hi:g} s, got {tau!r}")


def phase(t, alpha_s, tau):
    """Canonical system in closed form, ``s(t) = exp(-alpha_s t / tau)``.

    Parameters
    ----------
    t : array, shape (n,)
    alpha_s, tau : float

    Returns
    -------
    s : array, shape (n,)
    """
    return np.exp(-alpha_s * np.asarray(t, dtype=float) / tau)


def basis_centers(n_basis, alpha_s):
    """Centres ``c_i = s(t_i)`` for ``t_i`` spaced evenly in ``[0, tau]``, and widths from the
    spacing, ``h_i = 1 / (c_i - c_{i+1})**2`` (neighbours overlap at ``exp(-1)``).

    Returns
    -------
    centers, widths : array, shape (n_basis,)
    """
    c = np.exp(-alpha_s * np.linspace(0.0, 1.0, n_basis))
    if n_basis == 1:
        return c, np.ones(1)
    gaps = np.abs(np.diff(c))
    gaps = np.append(gaps, gaps[-1])
    return c, 1.0 / gaps**2


def forcing_features(s, centers, widths):
    """Rows of the forcing term's regression matrix: ``f(s) = forcing_features(s) @ w``.

    Parameters
    ----------
    s : array, shape (n,)
    centers, widths : array, shape (n_basis,)

    Returns
    -------
    array, shape (n, n_basis)
        ``s * psi_i(s) / sum_j psi_j(s)``.
    """
    s = np.asarray(s, dtype=float)
    # computed as (n_basis, n), so that the sums over the basis run along contiguous memory
    log_psi = np.subtract.outer(centers, s)
    log_psi *= log_psi
    log_psi *= -np.asarray(widths)[:, None]
    log_psi -= log_psi.max(axis=0)  # normalise before exp: no 0/0 far from centres
    psi = np.exp(log_psi, out=log_psi)
    psi *= s / psi.sum(axis=0)
    return psi.T


def _system_matrix(alpha_z, beta_z, tau):
    """``d/dt [e, z] = A [e, z] + [0, f / tau]`` with ``e = y - g``; shape (2, 2)."""
    return np.array([[0.0, 1.0], [-alpha_z * beta_z, -alpha_z]]) / tau


def _rk4_step(A, dt, x, b0, bm, b1):
    k1 = A @ x + b0
    k2 = A @ (x + 0.5 * dt * k1) + bm
    k3 = A @ (x + 0.5 * dt * k2) + bm
    k4 = A @ (x + dt * k3) + b1
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


@lru_cache(maxsize=64)
def _rk4_recurrence(alpha_z, beta_z, tau, dt):
    """One RK4 step of the transformation system, ``x+ = M x + Nt @ (f_0, f_1/2, f_1)``, and the
    second-order recurrence it gives (Cayley-Hamilton: ``M^2 - tr(M) M + det(M) I = 0``)::

        x_{k+2} - tr(M) x_{k+1} + det(M) x_k = sum_j taps[:, j] f(t_k + j dt/2),  j = 0..4

    Returns
    -------
    M : array, shape (2, 2)
    Nt : array, shape (2, 3)
        Input column of each RK4 stage (``b = [0, f / tau]`` at ``t, t + dt/2, t + dt``).
    taps : array, shape (2, 5)
    a : array, shape (3,)
        ``(1, -tr(M), det(M))``, the coefficients of the recurrence's left side.
    """
    A = _system_matrix(alpha_z, beta_z, tau)
    eye, zero = np.eye(2), np.zeros((2, 2))
    M = _rk4_step(A, dt, eye, zero, zero, zero)
    Nt = np.stack(
        [
            _rk4_step(A, dt, zero, *stage)[:, 1] / tau
            for stage in ((eye, zero, zero), (zero, eye, zero), (zero, zero, eye))
        ],
        axis=1,
    )
    tr = np.trace(M)
    # u_k = Nt @ f(t_k + (0, 1, 2) dt/2) enters as u_{k+1} + (M - tr(M) I) u_k
    taps = np.zeros((2, 5))
    taps[:, 2:] += Nt
    taps[:, :3] += (M - tr * eye) @ Nt
    return M, Nt, taps, np.array([1.0, -tr, np.linalg.det(M)])


def integrate(alpha_z, beta_z, tau, dt, x0, forcing_half_steps):
    """RK4 roll-out of the transformation system for several independent columns at once.

    Parameters
    ----------
    alpha_z, beta_z, tau : float
    dt : float
        Step size.
    x0 : array, shape (2, m)
        Initial ``[e, z]`` of each of the ``m`` columns (dimensions, or basis responses).
    forcing_half_steps : array, shape (2 n_steps + 1, m)
        ``f`` at ``t = 0, dt/2, dt, ..., n_steps dt``.

    Returns
    -------
    x : array, shape (n_steps + 1, 2, m)
        ``[e, z]`` at ``t = k dt``.
    """
    M, Nt, taps, a = _rk4_recurrence(alpha_z, beta_z, tau, dt)
    F = np.asarray(forcing_half_steps, dtype=float)
    n_steps = (F.shape[0] - 1) // 2
    x0 = np.asarray(x0, dtype=float)
    # the filter works on (row, column, time) arrays, returned as a (time, row, column) view: the
    # arithmetic on the results then runs along time, through contiguous memory
    v = np.empty(x0.shape + (n_steps + 1,))
    v[..., 0] = x0
    if n_steps >= 1:
        # inputs that make the filter's first two outputs x_0 and x_1, then
        # v[i, :, k] = sum_j taps[i, j] f_{2k+j} (k >= 0), from the (column, time) forcing
        v[..., 1] = M @ x0 + Nt @ F[:3] + a[1] * x0
    if n_steps >= 2:
        # summed into v tap by tap: a stack of the five windows costs five times the forcing in
        # new memory, and a new process pays for every page of it
        Ft, last = F.T, 2 * n_steps - 3
        term = np.empty((x0.shape[1], n_steps - 1))
        for i in range(2):
            out = np.multiply(Ft[:, 0:last:2], taps[i, 0], out=v[i, :, 2:])
            for j in range(1, 5):
                out += np.multiply(Ft[:, j : last + j : 2], taps[i, j], out=term)
    return _second_order(a, v).transpose(2, 0, 1)


def _second_order(a, v):
    """``y_k + a[1] y_(k-1) + a[2] y_(k-2) = v_k`` along the last axis of ``v`` (``y_(-1) = y_(-2)
    = 0``), as two first-order recurrences, one per root of ``z^2 + a[1] z + a[2]`` (the
    eigenvalues of ``M``); shape of ``v``. SciPy's ``lfilter`` computes the same, but importing
    ``scipy.signal`` costs most of a new process's start-up."""
    disc = a[1] ** 2 - 4 * a[2]
    if disc >= -1e-12 * a[1] ** 2:  # real: a critically damped DMP's double root falls either side
        q = np.sqrt(max(disc, 0.0))
        return _first_order((-a[1] - q) / 2, _first_order((-a[1] + q) / 2, v))
    root = (-a[1] + 1j * np.sqrt(-disc)) / 2
    return _first_order(np.conj(root), _first_order(root, v)).real


_POWERS = RecentCache(16)
"""``lam^-k`` and ``lam^k`` by ``(lam, n)`` (:func:`_powers`): every roll-out on one grid needs the
same ones, and they cost a third of a recurrence."""


def _powers(lam, n):
    """``lam^-k`` and ``lam^k`` for ``k = 0 .. n - 1``, read-only; shapes (n,)."""
    k = np.arange(n, dtype=float)
    up, down = lam**-k, lam**k
    up.flags.writeable = down.flags.writeable = False
    return up, down


def _first_order(lam, v):
    """``y_k = lam y_(k-1) + v_k`` along the last axis of ``v`` (``y_(-1) = 0``), as
    ``y_k = lam^k sum_(j <= k) lam^-j v_j``: a cumulative sum, per chunk of
    :data:`CHUNK_EXPONENT`, the state carried from one chunk to the next; shape of ``v``."""
    n, r = v.shape[-1], abs(lam)
    chunk = n if r >= 1 else max(1, int(CHUNK_EXPONENT / -np.log(r))) if r > 0 else 1
    up, down = _POWERS.get((lam, min(chunk, n)), lambda: _powers(lam, min(chunk, n)))
    y = np.empty(v.shape, dtype=np.result_type(v, lam))
    for start in range(0, n, chunk):
        m = min(chunk, n - start)
        part = y[..., start : start + m]
        np.cumsum(v[..., start : start + m] * up[:m], axis=-1, out=part)
        part *= down[:m]
        if start:
            part += (lam * down[:m]) * y[..., start - 1 : start]
    return y


def _acceleration(dmp, e, yd, f):
    """The transformation system solved for the acceleration at offset ``e = y - g``."""
    return (dmp.alpha_z * (-dmp.beta_z * e - dmp.tau * yd) + f) / dmp.tau**2


_FEATURES = RecentCache(8)
"""Basis values on a roll-out grid depend only on the basis, ``tau`` and the grid: computed once."""
_UNIT = RecentCache(8)
"""Sensitivities in units of ``tau`` on the grids of shared roll-outs (:meth:`DMP._unit_responses`)."""


@dataclass(frozen=True)
class Responses:
    """Sensitivities of the roll-out on a uniform grid (the same for every dimension).

    ``y(t) = g + P[:, 0] (y0 - g) + P[:, 1] z0 + Phi(t) @ w`` and likewise ``dy/dt`` with ``dP``,
    ``dPhi`` and ``d2y/dt2`` with ``ddP``, ``ddPhi``; for perturbed weights ``w - zeta``,
    ``y(t) = y_nominal(t) - Phi(t) @ zeta``.

    Attributes
    ----------
    t : array, shape (n,)
    P, dP, ddP : array, shape (n, 2)
        Response to a unit initial offset ``y0 - g`` (column 0) and unit initial ``z0`` (column 1).
    Phi, dPhi, ddPhi : array, shape (n, n_basis)
        Response to a unit weight of each basis function, from rest at the goal.
    """

    t: np.ndarray
    P: np.ndarray
    dP: np.ndarray
    ddP: np.ndarray
    Phi: np.ndarray
    dPhi: np.ndarray
    ddPhi: np.ndarray

    def stacked(self):
        """All of it as one array, shape (7 + 3 n_basis, n): ``t``, then the columns of ``P``,
        ``dP``, ``ddP``, ``Phi``, ``dPhi``, ``ddPhi``, each along time (as they are computed)."""
        return np.concatenate(
            [self.t[None], self.P.T, self.dP.T, self.ddP.T, self.Phi.T, self.dPhi.T, self.ddPhi.T]
        )

    @classmethod
    def from_stacked(cls, a):
        """Inverse of :meth:`stacked` (views of ``a``)."""
        nb = (len(a) - 7) // 3
        return cls(
            a[0], a[1:3].T, a[3:5].T, a[5:7].T, a[7 : 7 + nb].T, a[7 + nb : 7 + 2 * nb].T, a[7 + 2 * nb :].T
        )

    def motion(self, y0, goal, weights, rows=slice(None)):
        """Position, velocity and acceleration from rest at ``y0`` (d,) towards ``goal`` (d,) with
        ``weights`` (n_basis, d), on the grid ``t`` (or its ``rows``); each of shape (n, d)."""
        e0 = np.asarray(y0, dtype=float) - np.asarray(goal, dtype=float)

        def response(P, Phi, offset):
            # computed as (d, n) and returned as an (n, d) view, so the sums run along time
            out = weights.T @ Phi[rows].T
            out += e0[:, None] * P[rows, 0]
            out += offset
            return out.T

        return (
            response(self.P, self.Phi, np.asarray(goal, dtype=float)[:, None]),
            response(self.dP, self.dPhi, 0.0),
            response(self.ddP, self.ddPhi, 0.0),
        )


@dataclass(frozen=True)
class DMP:
    """A discrete DMP: learn from one demonstration, then roll out for any start, goal and tau.

    Construct with the meta-parameters and call :meth:`fit`, which returns a fitted copy::

        dmp = DMP(n_basis=20).fit(T, Y)

    Parameters
    ----------
    n_basis : int
        Basis functions per dimension.
    alpha_z : float
        Spring-damper gain.
    beta_z : float or None
        Defaults to ``alpha_z / 4`` (critical damping).
    alpha_s : float
        Canonical decay; the default 4 makes ``s(tau) = exp(-4)``.
    ridge : float
        Ridge regularisation of the weight fit, relative to the mean diagonal of the normal
        equations (keeps the weights of barely excited late basis functions bounded).

    Attributes (after fit)
    ----------------------
    y0, goal : array, shape (d,)
    tau : float
    weights : array, shape (n_basis, d)
    centers, widths : array, shape (n_basis,)
    """

    n_basis: int = 20
    alpha_z: float = 25.0
    beta_z: float | None = None
    alpha_s: float = DEFAULT_ALPHA_S
    ridge: float = 1e-8
    y0: np.ndarray | None = None
    goal: np.ndarray | None = None
    tau: float | None = None
    weights: np.ndarray | None = None
    centers: np.ndarray | None = None
    widths: np.ndarray | None = None

    def __post_init__(self):
        if int(self.n_basis) != self.n_basis or self.n_basis < 1:
            raise FieldError("n_basis", f"must be a positive integer, got {self.n_basis!r}")
        for name in ("alpha_z", "alpha_s"):
            v = getattr(self, name)
            if not np.isfinite(v) or v <= 0:
                raise FieldError(name, f"must be finite and > 0, got {v!r}")
        if self.beta_z is None:
            object.__setattr__(self, "beta_z", self.alpha_z / 4.0)
        elif not np.isfinite(self.beta_z) or self.beta_z <= 0:
            raise FieldError("beta_z", f"must be finite and > 0, got {self.beta_z!r}")
        for name in ("alpha_z", "beta_z", "alpha_s"):
            if getattr(self, name) < MIN_GAIN:
                raise FieldError(
                    name,
                    f"must be >= {MIN_GAIN:g} (a slower system barely moves within "
                    "the certified 3 tau), "
                    f"got {getattr(self, name)!r}",
                )
        if self.alpha_s > MAX_ALPHA_S:
            raise FieldError(
                "alpha_s",
                f"must be <= {MAX_ALPHA_S:g} (s(tau) = exp(-alpha_s) above "
                f"double precision), got {self.alpha_s!r}",
            )
        rate = _rate(float(self.alpha_z), float(self.beta_z))
        if rate > MAX_RATE:
            # an underdamped system is fast through its stiffness, an overdamped one through alpha_z
            name = "beta_z" if self.beta_z > self.alpha_z / 4.0 else "alpha_z"
            raise FieldError(
                name,
                f"= {getattr(self, name):.4g} gives the transformation system "
                f"(alpha_z = {self.alpha_z:.4g}, beta_z = {self.beta_z:.4g}) a rate of "
                f"{rate:.4g} / tau; RK4 steps of tau / 1000 integrate at most "
                f"{MAX_RATE:g} / tau accurately",
            )
        if self.tau is not None:
            _check_tau(self.tau, "tau")
        if self.centers is None:
            c, h = basis_centers(self.n_basis, self.alpha_s)
            object.__setattr__(self, "centers", c)
            object.__setattr__(self, "widths", h)

    # ------------------------------------------------------------------ learning
    def fit(self, T, Y):
        """Fit the weights to a demonstration by ridge-regularised least squares.

        Parameters
        ----------
        T : array, shape (n,)
            Strictly increasing sample times.
        Y : array, shape (n, d)
            Positions.

        Returns
        -------
        DMP
            A fitted copy, with ``y0 = Y[0]``, ``goal = Y[-1]``, ``tau = T[-1] - T[0]``.
        """
        T = np.asarray(T, dtype=float)
        Y = np.asarray(Y, dtype=float)
        if Y.ndim == 1:
            Y = Y[:, None]
        if T.ndim != 1 or Y.ndim != 2 or len(T) != len(Y):
            raise ValueError(f"T must have shape (n,) and Y shape (n, d); got {T.shape} and {Y.shape}")
        if len(T) < 4:
            raise ValueError(f"a demonstration needs at least 4 samples, got {len(T)}")
        if not (np.all(np.isfinite(T)) and np.all(np.isfinite(Y))):
            raise ValueError("the demonstration contains NaN or infinite values")
        if np.any(np.diff(T) <= 0):
            raise ValueError("demonstration times must be strictly increasing")
        t = T - T[0]
        tau = float(t[-1])
        _check_tau(tau, "the demonstration's duration (tau)")
        gap = np.diff(t)
        if gap.min() < MIN_SAMPLE_GAP * tau:
            k = int(np.argmin(gap))
            raise ValueError(
                f"samples {k} and {k + 1} are {gap[k]:.3g} s apart, less than "
                f"{MIN_SAMPLE_GAP:g} of the demonstration's duration {tau:.4g} s"
            )
        Yd = np.gradient(Y, t, axis=0, edge_order=2)
        Ydd = np.gradient(Yd, t, axis=0, edge_order=2)
        g = Y[-1]
        f_target = tau**2 * Ydd - self.alpha_z * (self.beta_z * (g - Y) - tau * Yd)
        X = forcing_features(phase(t, self.alpha_s, tau), self.centers, self.widths)
        XtX = X.T @ X
        lam = self.ridge * np.trace(XtX) / self.n_basis
        W = np.linalg.solve(XtX + lam * np.eye(self.n_basis), X.T @ f_target)
        return replace(self, y0=Y[0].copy(), goal=g.copy(), tau=tau, weights=W)

    @property
    def n_dims(self):
        """Number of spatial dimensions ``d``."""
        return self.weights.shape[1]

    def with_task(self, y0=None, goal=None, tau=None, weights=None):
        """A copy for a new start, goal, duration or weight matrix (``None`` keeps the current)."""

        def vec(v, old):
            return old if v is None else np.asarray(v, dtype=float).reshape(old.shape)

        return replace(
            self,
            y0=vec(y0, self.y0),
            goal=vec(goal, self.goal),
            tau=self.tau if tau is None else float(tau),
            weights=vec(weights, self.weights),
        )

    # ------------------------------------------------------------------ reproduction
    def _grid(self, t_end, samples_per_tau):
        # the shrink keeps rounding noise (3 tau / tau = 3.0000000000000004) from adding a step
        n_steps = max(1, int(np.ceil(t_end / self.tau * samples_per_tau * (1 - 1e-12))))
        dt = t_end / n_steps
        return dt, n_steps

    def _features_half_steps(self, dt, n_steps):
        basis = (self.alpha_s, self.tau, self.centers.tobytes(), self.widths.tobytes())
        finer = basis + (dt / 2, 2 * n_steps)

        def make():
            if finer in _FEATURES:
                # the same times, every other one, to the last bit (halving dt is exact): the
                # coarse grid of a certificate after its fine one; a view, as new memory costs a
                # new process more than reading it strided does
                return _FEATURES.get(finer, None)[::2]
            th = np.arange(2 * n_steps + 1) * (dt / 2)
            X = forcing_features(phase(th, self.alpha_s, self.tau), self.centers, self.widths)
            X.flags.writeable = False
            return X

        return _FEATURES.get(basis + (dt, n_steps), make)

    def _unit_responses(self, per_tau, n_steps, orders):
        """RK4's responses of ``(y - g, dy/du, d2y/du2)[:orders]`` to ``(y0 - g, dy/du(0), w)`` in
        the time ``u = t / tau``, on ``n_steps`` steps of ``1 / per_tau`` (:meth:`responses` for
        ``tau = 1``); shape (orders, 2 + n_basis, n_steps + 1), read-only. In ``u`` the DMP's
        equations hold no ``tau``, and RK4 with ``per_tau`` steps per ``tau`` commutes with the
        rescaling, so every process and every ``tau`` shares them: kept in memory and on disk
        (:func:`cdmp._cache.mapped`)."""
        key = (self.alpha_z, self.beta_z, self.alpha_s, self.centers.tobytes(), self.widths.tobytes())
        key += (per_tau, n_steps, orders)

        def compute():
            states = self.with_task(tau=1.0)._states(n_steps / per_tau, per_tau, orders > 2)[1:]
            return np.concatenate([x.T for x in states[:orders]])

        rows, n = orders * (2 + self.n_basis), n_steps + 1
        return _UNIT.get(key, lambda: mapped(repr(key).encode(), compute, (rows, n)).reshape(orders, -1, n))

    def rollout(self, t_end=None, samples_per_tau=1000, yd0=None, acceleration=True, shared=False):
        """Integrate the DMP from rest (or ``yd0``) at ``y0`` on ``[0, t_end]``.

        Parameters
        ----------
        t_end : float, optional
            Default ``3 * tau``.
        samples_per_tau : int
            Uniform RK4 steps per ``tau``.
        yd0 : array, shape (d,), optional
            Initial velocity, default zero.
        acceleration : bool
            Also compute the acceleration (else ``ydd`` is ``None``).
        shared : bool
            ``t_end`` is a whole number of steps and the motion is the superposition of the
            sensitivities on the grid (RK4 is linear in the start and the weights), kept on disk
            in units of ``tau`` and shared by every process and every ``tau``
            (:meth:`_unit_responses`); the same motion to rounding, without a recurrence. With
            the cache on disk off, the recurrence.

        Returns
        -------
        t : array, shape (n,)
        y, yd, ydd : array, shape (n, d)
            Position, velocity and acceleration.
        """
        t_end = 3.0 * self.tau if t_end is None else float(t_end)
        dt, n_steps = self._grid(t_end, samples_per_tau)
        t = np.arange(n_steps + 1) * dt
        z0 = np.zeros(self.n_dims) if yd0 is None else self.tau * np.asarray(yd0, dtype=float)
        if shared:
            per_tau = int(samples_per_tau)
            if per_tau != samples_per_tau or abs(t_end / self.tau * per_tau - n_steps) > 1e-9 * n_steps:
                raise ValueError(
                    f"t_end = {t_end!r} is not a whole number of steps of tau / {samples_per_tau}"
                )
        # without a cache on disk every process would integrate the 2 + n_basis sensitivities,
        # which costs more than the roll-outs they replace
        if shared and enabled():
            # every order is linear in (y0 - g, z0, w): one product each, scaled from u to t
            S = self._unit_responses(per_tau, n_steps, 3 if acceleration else 2)
            A = np.concatenate([self.y0[:, None] - self.goal[:, None], z0[:, None], self.weights.T], axis=1)
            out = np.matmul(A * (self.tau ** -np.arange(len(S)))[:, None, None], S)  # (orders, d, n)
            out[0] += self.goal[:, None]
            # returned as (n, d) views, so the sums ran along time
            y, yd, ydd = out[0].T, out[1].T, (out[2].T if acceleration else None)
            return t, y, yd, ydd
        # computed as (d, n): integrate() reads each dimension along time
        F = (self.weights.T @ self._features_half_steps(dt, n_steps).T).T
        x = integrate(self.alpha_z, self.beta_z, self.tau, dt, np.stack([self.y0 - self.goal, z0]), F)
        e, yd = x[:, 0], x[:, 1] / self.tau
        ydd = _acceleration(self, e, yd, F[::2]) if acceleration else None
        return t, e + self.goal, yd, ydd

    def forcing(self, t):
        """Forcing term ``f(s(t))`` at times ``t`` (n,); shape (n, d)."""
        return forcing_features(phase(t, self.alpha_s, self.tau), self.centers, self.widths) @ self.weights

    def acceleration(self, y, yd, f):
        """Transformation system solved for the acceleration, at any state (closed-loop use):
        ``d2y/dt2 = (alpha_z (beta_z (g - y) - tau dy/dt) + f) / tau^2``.

        Parameters
        ----------
        y, yd, f : array, shape (..., d)
            Position, velocity and forcing term.

        Returns
        -------
        array, shape (..., d)
        """
        return _acceleration(self, y - self.goal, yd, f)

    def responses(self, t_end=None, samples_per_tau=1000):
        """Sensitivities of position, velocity and acceleration to start, initial velocity and
        weights on a uniform grid (see :class:`Responses`). Computed once per DMP structure.

        Parameters
        ----------
        t_end : float, optional
            Default ``3 * tau``.
        samples_per_tau : int

        Returns
        -------
        Responses
        """
        t, e, vel, acc = self._states(t_end, samples_per_tau)
        return Responses(
            t=t, P=e[:, :2], dP=vel[:, :2], ddP=acc[:, :2], Phi=e[:, 2:], dPhi=vel[:, 2:], ddPhi=acc[:, 2:]
        )

    def _states(self, t_end=None, samples_per_tau=1000, acceleration=True):
        """The columns of :meth:`responses`, ``(y0 - g, z0, w)``: times (n,), and the responses of
        ``y - g``, ``dy/dt`` and (or ``None``) ``d2y/dt2``, each of shape (n, 2 + n_basis) as a
        view of (2 + n_basis, n) memory."""
        t_end = 3.0 * self.tau if t_end is None else float(t_end)
        dt, n_steps = self._grid(t_end, samples_per_tau)
        X = self._features_half_steps(dt, n_steps)
        m = 2 + self.n_basis
        x0 = np.zeros((2, m))
        x0[0, 0] = 1.0
        x0[1, 1] = 1.0
        F = np.concatenate(
            [np.zeros((2, X.shape[0])), X.T]
        ).T  # (column, time) memory, as integrate() reads it
        x = integrate(self.alpha_z, self.beta_z, self.tau, dt, x0, F)
        e, z = x[:, 0], x[:, 1]
        vel = z / self.tau
        acc = _acceleration(self, e, vel, F[::2]) if acceleration else None
        return np.arange(n_steps + 1) * dt, e, vel, acc

    # ------------------------------------------------------------------ serialisation
    def to_dict(self):
        """The JSON ``dmp`` block: everything needed to re-simulate the motion."""
        return {
            "alpha_z": float(self.alpha_z),
            "beta_z": float(self.beta_z),
            "alpha_s": float(self.alpha_s),
            "tau": float(self.tau),
            "y0": self.y0.tolist(),
            "goal": self.goal.tolist(),
            "centers": self.centers.tolist(),
            "widths": self.widths.tolist(),
            "weights": self.weights.tolist(),
        }

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict` (extra keys such as ``weights_nominal`` are ignored)."""
        c = np.asarray(d["centers"], dtype=float)
        return cls(
            n_basis=len(c),
            alpha_z=d["alpha_z"],
            beta_z=d["beta_z"],
            alpha_s=d["alpha_s"],
            y0=np.asarray(d["y0"], float),
            goal=np.asarray(d["goal"], float),
            tau=float(d["tau"]),
            weights=np.asarray(d["weights"], float),
            centers=c,
            widths=np.asarray(d["widths"], float),
        )
