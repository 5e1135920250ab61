"""Continuous-time certificate of an executed DMP motion, shared by every solver.

The certificate never looks at a solver's internals: it re-integrates the DMP ODE with the given
(perturbed) weights and proves, on three pieces of the time axis, that ``h(y(t), t) >= 0``:

1. **Samples.** RK4 on a uniform grid of step ``dt`` (default ``tau / 2000``) on ``[0, t_end]``;
   the integration error is bounded by the difference to a run with step ``2 dt`` (RK4's error
   at ``dt`` is about 1/15 of that difference, so this over-estimates it): ``|y(t_i) - y_i| <=
   err`` and ``|dy/dt(t_i) - v_i| <= err / tau``. Both runs are the superposition of RK4's
   responses to the start and to each weight (RK4 is linear in them, so this is the same run to
   rounding), kept on disk and checked there (:meth:`DMP.rollout` with ``shared``; with the
   cache off, the recurrence itself).
2. **Between samples.** ``h`` is ``L``-Lipschitz in ``x`` (``safe_set.lipschitz``: 1 for a
   Cartesian safe set, the arm's bound for a joint-space one) and ``L_t``-Lipschitz in ``t``
   (``L_t`` is the fastest shape speed). Every ``t`` is within ``dt/2`` of a sample ``t_i``, and
   on that stretch ``|dy/dt| <= |v_i| + err / tau + A_i |t - t_i|`` with ``A_i`` from
   :func:`local_acceleration_bound`, so the true motion stays within ``r_i = (|v_i| + err / tau)
   dt/2 + A_i dt^2/8 + err`` of the sample ``y_i``. For any sample ``j`` at which ``h`` is
   evaluated, the Lipschitz bounds then give on the stretch of ``i``

       h(y(t), t) >= h(y_j, t_j) - L (|y_i - y_j| + r_i) - L_t (|t_i - t_j| + dt/2),

   where ``|y_i - y_j|`` is the distance of the two samples themselves (RK4 gives every sample;
   only ``h`` is costly). With ``j = i`` this is the bound of a uniform certificate that
   evaluates ``h`` at every sample. :func:`cdmp.screen.screen` evaluates ``h`` at every
   :data:`~cdmp.screen.STRIDE`-th sample, bounds each stretch from the evaluated samples on
   either side, and refines (evaluates more samples in) every window between evaluated samples
   that holds a stretch whose bound is below 0 (or more than :data:`WITHIN` drops below the
   smallest bound at an evaluated sample, so that ``lower_bound`` stays informative), down to
   every sample. So every stretch is proved by this bound from an evaluated
   sample (what is certified is proved), and a stretch that the every-sample bound proves is
   proved here too, at the latest once its own sample is evaluated (what the uniform certificate
   certifies, this one does). ``min_h``, ``t_min`` and ``y_min`` are over the samples evaluated;
   a sample with ``h < 0`` always is (its bound is below its ``h``), so a motion that leaves the
   safe set is reported at a real sample outside it.
3. **Finer where it must be.** Where a stretch is still not proved with ``h`` at its sample
   positive, the motion is integrated again with half the step (and its error estimated anew
   against the run before), and items 1-2 prove, on that grid, the stretches that meet the ones
   not proved; at most :data:`MAX_REFINEMENTS` times. Every time of ``[0, t_end]`` is then
   covered by a stretch proved on some grid, or the certificate fails.
4. **After t_end.** Write ``x = (y - g, z)`` per dimension; ``dx/dt = A_s x + b f / tau`` with
   ``A_s`` Hurwitz. With ``P`` solving ``A_s^T P + P A_s = -I`` and ``W = sqrt(sum x^T P x)``,
   ``dW/dt <= -mu W + beta |f| / tau`` (``mu = 1 / (2 lambda_max(P))``, ``beta = sqrt(P_zz)``),
   and ``|f(s)| <= s max_i |w_i|``. Hence for ``t >= T``:
   ``|y(t) - g| <= max(W(T), beta s(T) max|w| / (tau mu)) / sqrt(lambda_min(P)) =: R``, and the
   ball of radius ``R`` around ``g`` is checked against the safe set for all ``t >= T`` with
   :meth:`SafeSet.tail_lower_bound`.
5. **A later T where the ball is too large.** ``T`` is the motion's ``t_end`` unless the ball
   there is not proved safe; then the ball at ``T + tau`` is tried, at most :data:`EXTENSIONS`
   times (the forcing bound in ``R`` falls by ``exp(-alpha_s)`` each time), and items 1-3 prove
   ``[0, T]`` for the first ``T`` whose ball is proved safe (else the last tried). The motion
   judged, and ``goal_error``, are still those at ``t_end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from .dmp import phase
from .screen import Screening, first_stride, screen

EXTENSIONS = 2
"""Times the sampled interval is extended by ``tau`` when the ball that holds the motion after its
end is not proved safe (module docstring, item 5): the forcing that keeps that ball large decays
by ``exp(-alpha_s)`` over each ``tau``."""
MAX_REFINEMENTS = 3
"""Times the certificate halves its step where a stretch is not proved but ``h`` at its samples is
positive (item 3 of the module docstring): the grid there is at most 8 times finer."""
WITHIN = 2.0
"""``h`` is evaluated wherever a stretch's bound is more than this many drops between samples below
the smallest bound at an evaluated sample (not only where it is below 0), so that
``lower_bound`` says how safe the motion is, not only that it is."""


class Motion(NamedTuple):
    """A motion sampled on a uniform grid: times (n,), position, velocity, acceleration (n, d)."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    ydd: np.ndarray


@dataclass
class Certificate:
    """What was proved about the executed motion, and the motion it was proved of.

    Attributes
    ----------
    certified : bool
    reason : str
        Why not, or what was proved.
    min_h : float
        Smallest ``h`` evaluated on ``[0, t_end]`` (at the samples the proof needed, on any of
        its grids), at time ``t_min`` and position ``y_min``.
    lower_bound : float
        Proved lower bound of ``h`` over the continuous motion on ``[0, t_end]``: what the proof
        needed (``h`` is evaluated only until each stretch's bound is ``>= 0`` and within
        :data:`WITHIN` drops of the smallest), not the tightest bound there is.
    n_samples, dt : int, float
        Samples and step of the certificate's grid.
    n_evaluated : int
        Evaluations of ``h`` the proof made, on all its grids.
    refinements : int
        Grids of half the step used after the first (module docstring, item 3).
    t_end : float
        End of the sampled interval (item 5 of the module docstring).
    tail_radius, tail_lower_bound : float
        Radius of the ball around the goal that contains the motion after ``t_end``, and the proved
        lower bound of ``h`` over that ball for ``t >= t_end``.
    goal_error : float
        ``|y(t_end) - g|`` at the motion's end.
    lipschitz : float
        The Lipschitz constant of ``h`` in ``x`` the proof used.
    motion : Motion
        The certified motion on the grid of ``samples_per_tau / 2`` steps per ``tau`` (not part of
        :meth:`to_dict`: a result stores its trajectory itself).
    """

    certified: bool
    reason: str
    min_h: float
    t_min: float
    y_min: list
    lower_bound: float
    t_end: float
    n_samples: int
    n_evaluated: int
    refinements: int
    dt: float
    integration_error: float
    between_samples: str
    tail_radius: float
    tail_lower_bound: float
    after_t_end: str
    goal_error: float
    goal_tolerance: float
    lipschitz: float
    motion: Motion = field(default=None, repr=False, compare=False)

    def to_dict(self):
        """JSON-ready fields; a bound that is not finite (nothing could be proved) becomes ``None``."""
        values = ((f.name, getattr(self, f.name)) for f in fields(self) if f.name != "motion")
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in values}


@lru_cache(maxsize=64)
def _lyapunov(alpha_z, beta_z, tau):
    """``P`` of the module docstring (item 4), its extreme eigenvalues and ``||A_s||_2``, per DMP
    gains, in closed form (LAPACK's first calls cost a new process more than the formulas).

    With ``A_s = [[0, 1], [-k, -c]] / tau`` (``k = alpha_z beta_z``, ``c = alpha_z``), the entries
    of ``A^T P + P A = -I`` give ``P = tau [[c / 2k + (1 + k) / 2c, 1 / 2k], [1 / 2k, (1 + k) /
    2ck]]``, whose determinant ``tau^2 (c^2 + (1 + k)^2) / (4 c^2 k)`` gives the smaller eigenvalue
    without cancellation; ``||A_s||^2`` is the larger eigenvalue of ``A_s^T A_s`` (trace ``(1 + k^2
    + c^2) / tau^2``, determinant ``k^2 / tau^4``)."""
    k, c = alpha_z * beta_z, alpha_z
    p, q, r = c / (2 * k) + (1 + k) / (2 * c), 1 / (2 * k), (1 + k) / (2 * c * k)
    lam_max = (p + r) / 2 + math.hypot((p - r) / 2, q)
    lam_min = (c * c + (1 + k) ** 2) / (4 * c * c * k) / lam_max
    # trace^2 - 4 det = ((k - 1)^2 + c^2) ((k + 1)^2 + c^2), a product of sums
    trace = 1 + k * k + c * c
    norm = math.sqrt((trace + math.sqrt(((k - 1) ** 2 + c * c) * ((k + 1) ** 2 + c * c))) / 2)
    return tau * np.array([[p, q], [q, r]]), tau * lam_min, tau * lam_max, norm / tau


def state_bound(dmp, x, t):
    """Bound on ``|y - g|`` and ``|z|`` for all times after ``t``, given the state ``x`` (2, d)
    at ``t`` (see the module docstring, item 4).

    Two bounds on ``W`` hold and the smaller is used: ``max(W(T), beta F_T / (tau mu))`` from the
    decay of ``W``, and ``W(T) + beta F_T / alpha_s`` from integrating ``beta |f| / tau`` with
    ``|f(t)| <= F_T exp(-alpha_s (t - T) / tau)``.
    """
    P, lam_min, lam_max, _ = _lyapunov(dmp.alpha_z, dmp.beta_z, dmp.tau)
    mu, beta = 1.0 / (2 * lam_max), np.sqrt(P[1, 1])
    W = np.sqrt(np.einsum("id,ij,jd->", x, P, x))
    f_max = float(phase(t, dmp.alpha_s, dmp.tau)) * np.linalg.norm(dmp.weights, axis=1).max()
    return min(max(W, beta * f_max / (dmp.tau * mu)), W + beta * f_max / dmp.alpha_s) / np.sqrt(lam_min)


def local_acceleration_bound(dmp, y, yd, t, dt, err):
    """Bound on ``|d2y/dt2|`` within ``dt/2`` of each sample; shape (n,).

    With ``x = (y - g, z)``: ``|dx/dt| <= ||A_s|| |x| + |f| / tau`` gives (Gronwall)
    ``|x| <= (|x_j| + err + F_j dt / (2 tau)) exp(||A_s|| dt / 2)`` near sample ``j``, where
    ``F_j = s(t_j - dt/2) max_i |w_i|`` bounds ``|f|`` (``f`` is ``s`` times a convex combination of
    the weight rows); then ``tau^2 |d2y/dt2| <= (alpha_z beta_z + alpha_z) |x| + F_j``.
    """
    norm_A = _lyapunov(dmp.alpha_z, dmp.beta_z, dmp.tau)[3]
    F = phase(t - dt / 2, dmp.alpha_s, dmp.tau) * np.linalg.norm(dmp.weights, axis=1).max()
    e = y - dmp.goal
    x = np.sqrt(np.einsum("ij,ij->i", e, e) + dmp.tau**2 * np.einsum("ij,ij->i", yd, yd))
    x = (x + err + F * dt / (2 * dmp.tau)) * np.exp(norm_A * dt / 2)
    return ((dmp.alpha_z * dmp.beta_z + dmp.alpha_z) * x + F) / dmp.tau**2


class _Run(NamedTuple):
    """RK4 on a uniform grid: times (n,), positions and velocities (n, d), step, and integration
    error (estimated against the run of twice the step)."""

    t: np.ndarray
    y: np.ndarray
    yd: np.ndarray
    dt: float
    err: float


class _Level(NamedTuple):
    """One grid of the proof: its run, largest acceleration bound, the samples it screens (bool
    (n,)) and its screening of ``h``."""

    run: _Run
    acc: float
    todo: np.ndarray
    screening: Screening

    @property
    def unproved(self):
        """The screened samples whose stretch this grid does not prove; bool (n,)."""
        return self.todo & ~(self.screening.lower >= 0)


def _largest_norm(D):
    """``np.linalg.norm(D, axis=1).max()`` for ``D`` (n, d), to the bit: its sums of squares,
    and one square root of the largest (the root is monotone and correctly rounded)."""
    return float(np.sqrt(np.add.reduce(D * D, axis=1).max()))


def _run(dmp, rolled, previous):
    """:class:`_Run` of the roll-out ``rolled`` (``dmp.rollout``'s ``t, y, yd``); ``previous`` is
    the run at twice the step, ``(y, yd)`` on its grid (item 1 of the module docstring)."""
    t, y, yd = rolled[:3]
    y_prev, yd_prev = previous
    # the Euclidean norm over the dimensions, since err bounds distances (the drop of h between
    # samples, the tail ball): in d dimensions the largest coordinate can be sqrt(d) times smaller
    err = max(_largest_norm(y[::2] - y_prev), dmp.tau * _largest_norm(yd[::2] - yd_prev))
    return _Run(t, y, yd, t[1] - t[0], err)


def _prove(dmp, safe_set, run, todo, stride):
    """Screen ``h`` on the grid of ``run`` at the samples ``todo`` (all if ``None``), each sample
    standing for the stretch of ``dt/2`` around it (item 2 of the module docstring)."""
    speed = np.sqrt(np.einsum("ij,ij->i", run.yd, run.yd))
    acc = local_acceleration_bound(dmp, run.y, run.yd, run.t, run.dt, run.err)
    L, dt, err = float(safe_set.lipschitz), run.dt, run.err
    drop = L * ((speed + err / dmp.tau) * dt / 2 + acc * dt**2 / 8 + err) + safe_set.speed * dt / 2
    screening = screen(
        safe_set.h, run.y, run.t, L, safe_set.speed, slack=drop, within=WITHIN, stride=stride, todo=todo
    )
    todo = np.ones(len(run.t), dtype=bool) if todo is None else todo
    return _Level(run, float(acc.max()), todo, screening)


def _at(values, mask):
    """``values[mask]``, or ``values`` itself where ``mask`` (n,) holds every sample."""
    return values if mask.all() else values[mask]


def _finer(unproved):
    """The samples of the grid of half the step whose stretches meet the stretches ``unproved``
    (n,) of this one: sample ``2i`` lies in stretch ``i``, sample ``2i + 1`` between ``i`` and
    ``i + 1``; bool (2n - 1,)."""
    todo = np.zeros(2 * len(unproved) - 1, dtype=bool)
    todo[::2] = unproved
    todo[1::2] = unproved[:-1] | unproved[1:]
    return todo


def _levels(dmp, safe_set, run, stride):
    """The grids of the proof over ``run``'s interval: ``run``'s own, then each of half the step
    of the one before over the stretches it could not prove, while ``h`` at their samples is
    positive (a finer grid cannot prove a stretch around a sample outside the safe set), at most
    :data:`MAX_REFINEMENTS` of them; list of :class:`_Level`."""
    t_end, steps_per_tau = run.t[-1], int(round(dmp.tau / run.dt))
    levels = [_prove(dmp, safe_set, run, None, stride)]
    while len(levels) <= MAX_REFINEMENTS:
        unproved = levels[-1].unproved
        if not unproved.any() or not np.all(levels[-1].screening.h[unproved] > 0):
            break
        previous = levels[-1].run
        finer = dmp.rollout(t_end, steps_per_tau << len(levels), acceleration=False)
        run = _run(dmp, finer, (previous.y, previous.yd))
        levels.append(_prove(dmp, safe_set, run, _finer(unproved), stride))
    return levels


def _tail(dmp, safe_set, run):
    """The radius of the ball around the goal that holds the motion after the end of ``run``,
    and the lower bound of ``h`` over it from then on (item 4 of the module docstring)."""
    x_end = np.stack([run.y[-1] - dmp.goal, dmp.tau * run.yd[-1]])
    radius = state_bound(dmp, x_end, run.t[-1]) + run.err
    return radius, safe_set.tail_lower_bound(dmp.goal, run.t[-1], radius)


def certify(dmp, safe_set, t_end=None, samples_per_tau=2000, goal_tolerance=1e-3, stride=None):
    """Certify that the DMP's executed motion stays in the safe set and reaches its goal.

    Parameters
    ----------
    dmp : DMP
        Fitted DMP with the weights to execute, start ``y0`` and goal.
    safe_set : SafeSet
    t_end : float, optional
        End of the motion, at least ``3 tau`` (the default), rounded up to a whole number of
        steps of the coarse grid; the end of the sampled interval unless it is extended
        (module docstring, item 5).
    samples_per_tau : int
        Certificate grid density (rounded down to an even number).
    goal_tolerance : float
        Largest accepted ``|y(t_end) - g|``.
    stride : int, optional
        Samples between the first evaluations of ``h`` (1: every sample); default
        :func:`cdmp.screen.first_stride` of the safe set.

    Returns
    -------
    Certificate
        With the motion it judged (``motion``, on the grid of ``samples_per_tau / 2`` steps per
        ``tau``, on ``[0, t_end]``).
    """
    t_end = max(3.0 * dmp.tau, 0.0 if t_end is None else float(t_end))
    half = samples_per_tau // 2
    # a whole number of coarse steps, so that every other fine sample is a coarse one
    t_end = dmp._grid(t_end, half)[1] * dmp.tau / half
    stride = first_stride(safe_set) if stride is None else stride
    for k in range(EXTENSIONS + 1):
        horizon = t_end + k * dmp.tau
        # the fine roll-out first: the coarse one's basis, where one is computed, is then every
        # other row of the fine one's
        fine = dmp.rollout(horizon, 2 * half, acceleration=False, shared=True)
        tc, yc, ydc, yddc = dmp.rollout(horizon, half, shared=True)
        base = _run(dmp, fine, (yc, ydc))
        radius, tail = _tail(dmp, safe_set, base)
        if tail >= 0 or not np.isfinite(radius):
            break
    levels = _levels(dmp, safe_set, base, stride)
    n_motion = int(round(t_end / (tc[1] - tc[0]))) + 1
    last = levels[-1]
    err = base.err
    L = float(safe_set.lipschitz)

    # the smallest h evaluated, on any grid; the proved bound: each grid's over the stretches it
    # proved, the last one's over all it screened
    def smallest(lv, values, mask):  # NaN first: an overflow is what must be reported
        if mask.all():  # the same first index of the least, without gathering every sample
            j = int(np.argmin(values))
        else:
            j = np.flatnonzero(mask)
            j = int(j[np.argmin(values[j])])
        return (-np.inf if np.isnan(values[j]) else values[j]), lv, j

    _, lv_min, j_min = min(
        (smallest(lv, lv.screening.h, lv.screening.evaluated) for lv in levels), key=lambda c: c[0]
    )
    pieces = [(lv, lv.todo & ~lv.unproved) for lv in levels[:-1]] + [(last, last.todo)]
    _, lv_low, j_low = min(
        (smallest(lv, lv.screening.lower, m) for lv, m in pieces if m.any()), key=lambda c: c[0]
    )
    lower_bound = float(lv_low.screening.lower[j_low])
    min_h = float(lv_min.screening.h[j_min])
    n_evaluated = int(sum(lv.screening.evaluated.sum() for lv in levels))
    finite = all(np.isfinite(_at(lv.screening.lower, lv.todo)).all() for lv in levels)
    miss = base.y[2 * (n_motion - 1)] - dmp.goal
    goal_error = float(np.sqrt(miss @ miss))  # np.linalg.norm's formula, without its checks

    refined = (
        f"; where that did not prove it, on grids of step down to dt / {2 ** (len(levels) - 1)} "
        f"(integration error there at most {last.run.err:.2g})"
        if len(levels) > 1
        else ""
    )
    between = (
        f"h is {L:.4g}-Lipschitz in x and {safe_set.speed:.3g}-Lipschitz in t; every time is within "
        f"dt/2 = {base.dt / 2:.3g} s of one of {len(base.t)} samples, where the acceleration is at "
        f"most {levels[0].acc:.3g} and the integration error (estimated by step doubling) at most "
        f"{err:.2g}; h was evaluated at {n_evaluated} samples and bounded at the others from the "
        f"nearest evaluated ones{refined}; so h >= {lower_bound:.4g} on [0, {horizon:.4g}] s"
    )
    after = (
        f"for t >= {horizon:.4g} s the motion stays within {radius:.3g} of the goal "
        f"(Lyapunov bound with the forcing below {phase(horizon, dmp.alpha_s, dmp.tau):.2g} "
        f"max|w|), where h >= {tail:.4g}"
    )
    if not (finite and np.isfinite(min_h) and np.isfinite(goal_error)):
        certified = False
        reason = "the motion or its safe set has non-finite values (overflow): nothing is proved"
    elif lower_bound < 0:
        certified = False
        if min_h < 0:
            reason = (
                f"the motion leaves the safe set: h = {min_h:.4g} at t = {lv_min.run.t[j_min]:.4g} s, "
                f"y = {np.round(lv_min.run.y[j_min], 4).tolist()}"
            )
        else:
            reason = (
                f"the safety margin is too thin to prove: h >= {min_h:.3g} at every sample "
                f"but only h >= {lower_bound:.3g} between samples near t = {lv_low.run.t[j_low]:.4g} s"
            )
    elif goal_error > goal_tolerance:
        certified = False
        reason = f"the motion ends {goal_error:.3g} from the goal (tolerance {goal_tolerance:.3g})"
    elif not tail >= 0:
        certified = False
        reason = (
            f"after t = {horizon:.4g} s the motion is only known to stay within {radius:.3g} of "
            f"the goal, and that ball is not proved safe (h >= {tail:.3g})"
        )
    else:
        certified = True
        reason = f"proved: {between}; and {after}"
    return Certificate(
        certified=certified,
        reason=reason,
        min_h=min_h,
        t_min=float(lv_min.run.t[j_min]),
        y_min=lv_min.run.y[j_min].tolist(),
        lower_bound=lower_bound,
        t_end=float(horizon),
        n_samples=len(base.t),
        n_evaluated=n_evaluated,
        refinements=len(levels) - 1,
        dt=float(base.dt),
        integration_error=float(err),
        between_samples=between,
        tail_radius=float(radius),
        tail_lower_bound=float(tail),
        after_t_end=after,
        goal_error=goal_error,
        goal_tolerance=float(goal_tolerance),
        lipschitz=L,
        motion=Motion(tc[:n_motion], yc[:n_motion], ydc[:n_motion], yddc[:n_motion]),
    )
