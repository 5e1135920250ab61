"""The paper's CDMP transcription: Hermite-Simpson direct collocation, solved by IPOPT.

Decision variables are ``zeta`` (n_basis, d) and the states ``(y_k, z_k)`` at ``n`` nodes
``t_k = k H / (n - 1)``. The phase ``s(t)`` is known in closed form, so the forcing term at the
nodes and at the interval midpoints, ``f = forcing_features(s(t)) @ (w - zeta)``, is linear in the
decision variables, and so are the collocation equations. Per interval ``[t_k, t_k+1]`` of length
``dt``, with ``x = (y, z)`` and ``dx/dt = F(x, t)`` the DMP transformation system (compressed form)::

    x_m       = (x_k + x_k+1) / 2 + dt / 8 (F_k - F_k+1)
    x_k+1 - x_k = dt / 6 (F_k + 4 F(x_m, t_m) + F_k+1)

and at every node::

    h(y_k, t_k) >= delta                                   (safe set, tightened)
    dh/dx . z_k / tau + dh/dt + gamma (h - delta) >= 0     (zeroing barrier function)
    |y_k - y_nominal(t_k)|^2 <= epsilon^2                   (if epsilon is given)
    speed z_k / tau and acceleration dz_k/dt / tau within the limits (if given)
    |y_n-1 - g|^2 <= goal_tolerance^2                      (goal reached at the horizon)

The constraints hold only at the nodes: between them the motion is not constrained, which is the
fidelity gap the certificate exposes (a coarse grid can step over an obstacle).

The default horizon is ``H = 2 tau``: with ``alpha_s = 4`` the phase is ``s(2 tau) = 3e-4``, so
the forcing term is nearly off, and the spring-damper's time constant is ``tau / 12.5``, so the
motion has settled at the goal; the certificate covers the rest, up to ``3 tau`` and beyond. The
goal is a position tolerance rather than "at rest at g": the DMP converges to ``g`` by itself, and
the tolerance only keeps a perturbed motion from arriving late, after the constrained horizon.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from .._interp import interpolate
from ..dmp import forcing_features, phase
from ..errors import FieldError
from . import time_budget
from ._casadi import _Callback
from ._status import status_of, time_limit_status
from .shared import Start, conclude, first_certified, initial_guesses

MAX_POINTS = 2000
"""Largest accepted grid: IPOPT's KKT system grows with it, and far larger grids exhaust memory
(benchmarks/README.md has the measurements)."""

_NODE_TIGHT = 0.97
"""Factor on the deviation bound and the limits at the nodes: between nodes the motion exceeds
them by the discretisation error, which this margin covers at the grids the experiments use."""


def _features(dmp, t):
    """Forcing-term regression rows at times ``t`` (n,); shape (n, n_basis)."""
    return forcing_features(phase(t, dmp.alpha_s, dmp.tau), dmp.centers, dmp.widths)


def _states(dmp, responses, zeta, t):
    """Position and scaled velocity of the roll-out with weights ``w - zeta`` at ``t`` (n,).

    Returns
    -------
    y, z : array, shape (n, d)
    """
    R = responses
    W = dmp.weights - zeta
    e0 = dmp.y0 - dmp.goal
    y = dmp.goal + interpolate(t, R.t, R.P[:, :1]) * e0 + interpolate(t, R.t, R.Phi) @ W
    yd = interpolate(t, R.t, R.dP[:, :1]) * e0 + interpolate(t, R.t, R.dPhi) @ W
    return y, dmp.tau * yd


class _Constraints:
    """Stacked constraint blocks ``lb <= g <= ub``."""

    def __init__(self):
        self.g, self.lb, self.ub = [], [], []

    def add(self, expr, lb, ub):
        expr = ca.vec(expr)
        self.g.append(expr)
        self.lb.append(np.broadcast_to(lb, expr.shape[0]))
        self.ub.append(np.broadcast_to(ub, expr.shape[0]))

    def stacked(self):
        return ca.vertcat(*self.g), np.concatenate(self.lb), np.concatenate(self.ub)


class _Transcription:
    """The collocation NLP of one problem on one grid, with its IPOPT solver built once.

    Parameters
    ----------
    problem : Problem
    t : array, shape (n,)
        Uniform nodes from 0 to the horizon.
    y_nominal : array, shape (n, d)
        The nominal roll-out at the nodes (reference of the deviation bound).
    options : dict
        ``nlpsol`` options.
    deadline, limit : float, optional
        ``time.perf_counter()`` at which IPOPT is stopped, and the time limit (seconds) that
        stands for. IPOPT's iteration callback stops it: its own ``max_wall_time`` is fixed when
        the solver is built, and would give every start the whole limit.

    Attributes
    ----------
    solver : casadi.Function
        ``nlpsol`` with parameter ``p = safe_set.params()``.
    lbx, ubx, lbg, ubg : array
    """

    def __init__(self, problem, t, y_nominal, options, deadline=np.inf, limit=np.inf):
        dmp, safe = problem.dmp, problem.safe_set
        n, (nb, d) = len(t), dmp.weights.shape
        self.shape = (nb, d)
        tau, delta = dmp.tau, problem.delta
        # MX graph: the safe set's function stays one mapped call, so the NLP's derivatives are
        # made from one copy of it; inlined as SX they were made for every node, which costs
        # more than the solve on every scene measured and far more on a whole arm
        zeta = ca.MX.sym("zeta", nb, d)
        Y = ca.MX.sym("y", d, n)
        Z = ca.MX.sym("z", d, n)
        p = ca.MX.sym("p", len(safe.params()))
        W = dmp.weights - zeta
        goal = ca.DM(dmp.goal)

        def rates(Y, Z, t_cols):
            """(dy/dt, dz/dt) of the transformation system at the columns of Y, Z (d, m)."""
            f = ca.mtimes(ca.DM(_features(dmp, t_cols)), W).T
            G = ca.repmat(goal, 1, Y.shape[1])
            return Z / tau, (dmp.alpha_z * (dmp.beta_z * (G - Y) - Z) + f) / tau

        dt = t[1] - t[0]
        Yd, Zd = rates(Y, Z, t)
        Ym = 0.5 * (Y[:, :-1] + Y[:, 1:]) + dt / 8 * (Yd[:, :-1] - Yd[:, 1:])
        Zm = 0.5 * (Z[:, :-1] + Z[:, 1:]) + dt / 8 * (Zd[:, :-1] - Zd[:, 1:])
        Ydm, Zdm = rates(Ym, Zm, t[:-1] + dt / 2)

        c = _Constraints()
        c.add(Y[:, 1:] - Y[:, :-1] - dt / 6 * (Yd[:, :-1] + 4 * Ydm + Yd[:, 1:]), 0, 0)
        c.add(Z[:, 1:] - Z[:, :-1] - dt / 6 * (Zd[:, :-1] + 4 * Zdm + Zd[:, 1:]), 0, 0)
        # not at node 0: the start state is fixed, so no zeta can change h or dh/dt there
        h, dh_dx, dh_dt = safe.casadi_function().map(n - 1)(Y[:, 1:], ca.DM(t[1:]).T, p)
        c.add(h, delta, np.inf)
        c.add(ca.sum1(dh_dx * Yd[:, 1:]) + dh_dt + problem.gamma * (h - delta), 0, np.inf)
        # node-wise bounds are imposed tighter: between nodes the motion exceeds them by the
        # discretisation error, and Problem.violations checks them on the certificate's grid
        eps, v_max, a_max = (
            None if b is None else _NODE_TIGHT * b
            for b in (problem.epsilon, problem.limits.max_speed, problem.limits.max_acceleration)
        )
        if eps is not None:
            c.add(ca.sum1((Y - ca.DM(y_nominal.T)) ** 2), -np.inf, eps**2)
        c.add(ca.sumsqr(Y[:, -1] - goal), -np.inf, problem.goal_tol**2)

        z_max = np.full((d, n), np.inf)
        if v_max is not None and v_max.size == d:
            z_max[:] = tau * v_max[:, None]
        elif v_max is not None:
            c.add(ca.sum1(Z**2), -np.inf, (tau * v_max[0]) ** 2)
        if a_max is not None and a_max.size == d:
            c.add(Zd / tau, np.tile(-a_max, n), np.tile(a_max, n))
        elif a_max is not None:
            c.add(ca.sum1((Zd / tau) ** 2), -np.inf, a_max[0] ** 2)
        # the initial state (y0, z0 = 0) is fixed through the bounds of the first node
        lb_y, ub_y = np.full((d, n), -np.inf), np.full((d, n), np.inf)
        lb_y[:, 0] = ub_y[:, 0] = dmp.y0
        lb_z, ub_z = -z_max, z_max.copy()
        lb_z[:, 0] = ub_z[:, 0] = 0.0

        x = ca.vertcat(ca.vec(zeta), ca.vec(Y), ca.vec(Z))
        g, self.lbg, self.ubg = c.stacked()
        free = np.full(nb * d, np.inf)
        self.lbx = np.concatenate([-free, lb_y.ravel("F"), lb_z.ravel("F")])
        self.ubx = np.concatenate([free, ub_y.ravel("F"), ub_z.ravel("F")])
        # IPOPT's iteration callback, with nlpsol's outputs as inputs (x, f, g, lam_x, lam_g, lam_p)
        # it does not read: it asks IPOPT to stop once time.perf_counter() passes the deadline
        self.limit = limit
        sx, sf, sg, sp = (ca.Sparsity.dense(k, 1) for k in (x.numel(), 1, g.numel(), p.numel()))
        self._stop = _Callback(
            "cdmp_deadline",
            [sx, sf, sg, sx, sg, sp],
            [sf],
            lambda *_: [float(time.perf_counter() >= deadline)],
        )
        self.solver = ca.nlpsol(
            "cdmp_collocation",
            "ipopt",
            {"x": x, "p": p, "f": ca.sumsqr(zeta), "g": g},
            dict(options, iteration_callback=self._stop),
        )

    def pack(self, zeta, y, z):
        """Decision vector from ``zeta`` (n_basis, d) and node states ``y``, ``z`` (n, d).

        The NLP holds ``vec`` (column-major) of ``zeta`` and of the (d, n) state matrices; the
        latter is the row-major flattening of the (n, d) arrays.
        """
        return np.concatenate([zeta.ravel("F"), y.ravel(), z.ravel()])

    def unpack(self, x):
        """Inverse of :meth:`pack`: ``zeta`` (n_basis, d), ``y`` and ``z`` (n, d)."""
        nb, d = self.shape
        x = np.asarray(x).reshape(-1)
        y, z = np.split(x[nb * d :], 2)
        return x[: nb * d].reshape((nb, d), order="F"), y.reshape(-1, d), z.reshape(-1, d)

    def run(self, x0, p):
        """Solve from ``x0``; returns (zeta, cost, iterations, SolverStatus, seconds)."""
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        seconds = time.perf_counter() - t0
        stats = self.solver.stats()
        # a stop requested by the iteration callback is the deadline's (:class:`_Deadline`)
        status = status_of(stats, time_limit_status(self.limit))
        return self.unpack(sol["x"])[0], float(sol["f"]), int(stats["iter_count"]), status, seconds


def solve(problem, n_points=50, horizon=None, max_iter=500, ipopt_options=None, time_limit=None):
    """Solve a CDMP problem by Hermite-Simpson collocation (the paper's method).

    Parameters
    ----------
    problem : Problem
    n_points : int
        Collocation nodes, uniformly spaced on ``[0, horizon]``, ``>= 2``.
    horizon : float, optional
        End of the collocated interval, default ``2 tau`` (see the module docstring).
    max_iter : int
        IPOPT iteration limit per start.
    ipopt_options : dict, optional
        Further IPOPT options by their IPOPT names (``{"tol": 1e-10}``).
    time_limit : float, optional
        Seconds the solve may take (default ``DEFAULT_TIME_LIMIT["collocation"]``): checked
        between starts and at every IPOPT iteration.

    Returns
    -------
    Result
        ``solver`` holds ``method``, ``n_points``, ``horizon``, ``iterations`` (over all starts),
        ``status``, ``success``, ``message`` and ``cost`` of the start used, ``starts`` (tried)
        and ``start_used``.
        ``timing['solve_s']`` and ``timing['certify_s']`` cover every start.

    Notes
    -----
    Starts follow :func:`~cdmp.solvers.shared.first_certified`: the nominal motion, then detours from
    the smallest up, until one is certified.
    """
    t_call = time.perf_counter()
    limit = time_budget(time_limit, "collocation")
    if problem.via_points:
        raise FieldError("via_points", "are not supported by the collocation method; use method='exact'")
    if int(n_points) != n_points or not 2 <= n_points <= MAX_POINTS:
        raise FieldError("n_points", f"must be an integer from 2 to {MAX_POINTS}, got {n_points!r}")
    dmp = problem.dmp
    horizon = 2.0 * dmp.tau if horizon is None else float(horizon)
    if not (np.isfinite(horizon) and horizon > 0):
        raise FieldError("horizon", f"must be > 0, got {horizon!r}")
    t = np.linspace(0.0, horizon, int(n_points))
    responses = dmp.responses(max(problem.t_end, horizon))
    y_nominal, _ = _states(dmp, responses, np.zeros_like(dmp.weights), t)
    # MUMPS' automatic fill-reducing ordering (ICNTL(7) = 7) costs several times more per
    # iteration than AMD (0) on these small KKT systems with dense zeta columns
    options = {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(max_iter),
        "ipopt.mumps_pivot_order": 0,
    }
    options.update({f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()})

    t0 = time.perf_counter()
    nlp = _Transcription(problem, t, y_nominal, options, t_call + limit, limit)
    build_s = time.perf_counter() - t0

    p = problem.safe_set.params()
    t_start = time.perf_counter()

    def attempt(start):
        if time.perf_counter() >= t_call + limit:
            # the build took the whole limit (CasADi cannot be stopped while it builds): IPOPT's
            # first iteration alone could take as long again, so the start is only certified
            zeta, cost, iterations, status, seconds = (
                start.zeta,
                float(np.sum(start.zeta**2)),
                0,
                time_limit_status(limit),
                0.0,
            )
        else:
            zeta, cost, iterations, status, seconds = nlp.run(
                nlp.pack(start.zeta, *_states(dmp, responses, start.zeta, t)), p
            )
        info = {
            "method": "collocation",
            "n_points": int(n_points),
            "horizon": horizon,
            "iterations": iterations,
            "cost": cost,
        }
        return conclude(problem, zeta, status, info, build_s, seconds)

    guesses = initial_guesses(problem, responses)
    return first_certified(
        [Start("nominal" if i == 0 else f"detour {i}", g) for i, g in enumerate(guesses)],
        attempt,
        t_start,
        t_call + limit,
        limit,
    )
