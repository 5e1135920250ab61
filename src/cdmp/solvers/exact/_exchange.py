"""The exact method's exchange (cutting-plane) loop: solve at the constraint points, check every
constraint on the dense grid, add points over every violated stretch, re-solve warm; and the task
data it works on."""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..._cache import RecentCache, cached
from ..._interp import interpolate
from ...dmp import Responses
from ...screen import first_stride, screen
from .._status import Outcome, SolverStatus
from ..shared import path_is_blocked
from ._nlp import _TIGHT, Target, targets

ADD_PER_RUN = 8
"""Points the exchange loop adds over each violated stretch in its first round (besides its worst
point); doubled every round."""
MAX_ROUNDS_INSIDE = 3
"""A start is given up (:data:`PASSES_THROUGH`) when, this many exchange rounds in a row, its
solution enters the unsafe set between its points: it is on the wrong side of a thin obstacle (the
nominal motion through a wall), and more points only move where it slips through."""
PASSES_THROUGH = SolverStatus(
    Outcome.PASSES_THROUGH, "the motion keeps passing through an obstacle between the constraint points"
)
"""How such a start ends."""
RELAXED_RATES = (8, 4, 2, 1)
"""Multiples of ``gamma`` of the continuation that a start retries with when it fails at ``gamma``."""

_RESPONSES = RecentCache(16)
"""Sensitivities by DMP structure and grid (:func:`responses`)."""


def responses(dmp, t_end, samples_per_tau):
    """The sensitivities of :meth:`DMP.responses`, kept: they depend only on the DMP's structure
    and ``tau``, not on its task. And on ``tau`` only as a time scale (in ``u = t / tau`` the
    DMP's equations hold no ``tau``, and RK4 with ``samples_per_tau`` steps per ``tau`` commutes
    with the rescaling), so the cache on disk (:func:`cdmp._cache.cached`) holds them for
    ``tau = 1``, shared by every duration, and they are rescaled."""
    key = (
        dmp.alpha_z,
        dmp.beta_z,
        dmp.alpha_s,
        dmp.tau,
        dmp.centers.tobytes(),
        dmp.widths.tobytes(),
        t_end,
        samples_per_tau,
    )

    def rescaled():
        tau, span = dmp.tau, round(t_end / dmp.tau, 12)  # 3 tau / tau is not always 3.0
        stacked = cached(
            repr(key[:3] + key[4:6] + (span, samples_per_tau)).encode(),
            lambda: dmp.with_task(tau=1.0).responses(span, samples_per_tau).stacked(),
        )
        return _rescale(Responses.from_stacked(stacked), tau)

    return _RESPONSES.get(key, rescaled)


def _rescale(unit, tau):
    """The sensitivities ``unit`` of ``tau = 1`` for ``tau``: time times ``tau``, every derivative
    divided by ``tau`` per order. In place: a new process's first arrays of this size cost a page
    fault per page to fill, as many again as reading them did."""
    t = unit.t
    t *= tau
    for a, power in ((unit.dP, 1), (unit.dPhi, 1), (unit.ddP, 2), (unit.ddPhi, 2)):
        a /= tau**power
    return unit


class Task:
    """One task (a problem of the planner's structure) on the planner's dense grid: the nominal
    motion, and what the order of starts and the loop ask about it, each found once when first
    needed.

    Parameters
    ----------
    problem : Problem
    R : Responses
        Sensitivities on the dense grid.
    coarse : array of int
        Grid indices of the initial constraint points.
    """

    def __init__(self, problem, R, coarse):
        self.problem, self.R, self.coarse = problem, R, coarse
        dmp = problem.dmp
        self.nominal = R.motion(dmp.y0, dmp.goal, dmp.weights)
        """Nominal ``y, dy/dt, d2y/dt2`` on the grid, (n, d) each."""

    @cached_property
    def targets(self):
        """The :class:`Target` data of every target (via points, then the goal): the nominal
        position and the sensitivities at its time, interpolated linearly between the grid's
        samples, as :meth:`~cdmp.problem.Problem.violations` judges a via point on the
        certificate's samples (the same times); the goal, at ``t_end``, is the grid's last row.
        (Sensitivities integrated to each via point's own time cost a roll-out, and a file in the
        cache on disk, per via point of every new scene.)"""
        R, y_nom = self.R, self.nominal[0]
        *vias, goal = targets(self.problem)
        at = [v.t for v in vias]
        rows = zip(interpolate(at, R.t, y_nom), interpolate(at, R.t, R.Phi)) if vias else []
        return [
            Target(y, phi, np.concatenate([via.point, [_TIGHT * via.tolerance]]))
            for via, (y, phi) in zip([*vias, goal], [*rows, (y_nom[-1], R.Phi[-1])])
        ]

    @cached_property
    def nominal_check(self):
        """:meth:`margins` of the nominal motion, and its ``h`` (exact below ``delta / 2``);
        shapes (n,). Found once: the order of starts and the seeds read it."""
        return self.margins(np.zeros_like(self.problem.dmp.weights), level=0.5 * self.problem.delta)

    @cached_property
    def nominal_h(self):
        """``h`` of the nominal motion, exact wherever it is below ``2 delta``; shape (n,): the
        detours look at the stretch the nominal motion spends there
        (:func:`~cdmp.solvers.shared.initial_guesses`). Screened again at that level only when
        they are made: an arm's re-plan usually starts from the previous solution, and the higher
        level evaluates its ``h`` at more of the grid (a Gen3 wall 23 against 9 ms CPU). A safe
        set that is not screened (:func:`~cdmp.screen.first_stride`) has it exactly in
        :attr:`nominal_check` already."""
        if first_stride(self.problem.safe_set) == 1:
            return self.nominal_check[1]
        return self.margins(np.zeros_like(self.problem.dmp.weights), level=2 * self.problem.delta)[1]

    @property
    def nominal_margins(self):
        """:meth:`margins` of the nominal motion; shape (n,)."""
        return self.nominal_check[0]

    @cached_property
    def seeds(self):
        """Grid indices of the worst point of every stretch the nominal motion violates."""
        return set(violated_points(self.nominal_margins, per_run=0))

    @cached_property
    def blocked(self):
        """Whether an obstacle blocks the nominal path (:func:`~cdmp.solvers.path_is_blocked`).
        It reads ``h`` where the nominal motion is the most violated: where that is below ``delta
        / 2``, :attr:`nominal_check` has it exactly (every other sample is above it, exactly or as
        a bound), else :attr:`nominal_h`."""
        h = self.nominal_check[1]
        if not h.min() < 0.5 * self.problem.delta:
            h = self.nominal_h
        return path_is_blocked(self.problem, self.R, self.nominal, h)

    def margins(self, Z, level=None):
        """Dense check of the motion with weights ``w - Z``: for each grid time, the smallest
        relative margin of the untightened constraints (negative = violated), and ``h``; shapes
        (n,).

        ``h`` is screened (:func:`~cdmp.screen.screen`): exact wherever it is below ``level``
        (default ``delta / 2``, where its margin is negative), a lower bound of at least
        ``level`` elsewhere. So are the margins of ``h``: the violated points and their values
        are those of ``h`` evaluated everywhere. The nominal motion's are :attr:`nominal_check`,
        found once."""
        if level is None and not np.any(Z):
            return self.nominal_check
        pr, R = self.problem, self.R
        y_nom, v_nom, a_nom = self.nominal

        def change(S):  # S @ Z, computed as (d, n) like the nominal motion
            return (Z.T @ S.T).T

        dy = change(R.Phi)
        safe = pr.safe_set
        level = 0.5 * pr.delta if level is None else level
        L, stride = float(safe.lipschitz), first_stride(safe)
        h = screen(safe.h, y_nom - dy, R.t, L, safe.speed, level=level, stride=stride).lower
        m = (h - 0.5 * pr.delta) / pr.h_scale
        m[0] = np.inf  # h at the fixed start is not the solver's to change (see the coarse grid)
        if pr.epsilon is not None:
            m = np.minimum(m, (pr.epsilon - np.linalg.norm(dy, axis=1)) / pr.epsilon)
        for bound, vec, S in (
            (pr.limits.max_speed, v_nom, R.dPhi),
            (pr.limits.max_acceleration, a_nom, R.ddPhi),
        ):
            if bound is None:
                continue
            vec = vec - change(S)
            if bound.size == 1:
                m = np.minimum(m, (bound[0] - np.linalg.norm(vec, axis=1)) / bound[0])
            else:
                m = np.minimum(m, ((bound - np.abs(vec)) / bound).min(axis=1))
        return m, h


def violated_points(margins, per_run, limit=64):
    """Points to add for every run of consecutive violations (worst run first): its worst point
    and up to ``per_run`` points spread over the run widened by its own length on each side. One
    point per run is not enough for a thin obstacle: the motion then only slips through it
    between the points, a little further along, round after round."""
    bad = margins < 0
    if not bad.any():
        return []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    runs = sorted(zip(edges[::2], edges[1::2]), key=lambda r: margins[r[0] : r[1]].min())
    picks = []
    for a, b in runs:
        lo, hi = max(a - (b - a), 1), min(b + (b - a), len(margins))
        picks.append(a + int(np.argmin(margins[a:b])))
        if per_run:
            picks += _spread(lo, hi - 1, min(per_run, hi - lo)).tolist()
    return list(dict.fromkeys(picks))[:limit]


def _spread(lo, hi, n):
    """Up to ``n`` grid indices spread evenly from ``lo`` to ``hi``, in order, without repeats;
    int array. (Not ``np.unique``: its first call imports ``numpy.ma``, a cost of every new
    process.)"""
    idx = np.linspace(lo, hi, n).round().astype(int)
    return idx[np.concatenate([[True], np.diff(idx) > 0])]


@dataclass
class Run:
    """Where one start's exchange loop ended: ``zeta`` (n_basis, d), the multipliers of its last
    NLP solve (or ``None``), how it ended, the iterations spent, its constraint points (sorted
    grid indices) and the per-axis bounds imposed at its end (keys of ``NLPs.rows``, in the order
    imposed: the order of their multipliers in ``lam``)."""

    zeta: np.ndarray
    lam: np.ndarray | None
    status: SolverStatus
    iterations: int
    points: list
    rows: tuple = ()


class ExchangeLoop:
    """The exchange loop of a planner.

    Parameters
    ----------
    nlps : NLPs
    max_rounds : int
        Rounds per solve at one ``gamma``.
    max_iter : int
        Iteration budget of one start, shared by its rounds and its continuation in ``gamma``.
    """

    def __init__(self, nlps, max_rounds, max_iter):
        self.nlps, self.max_rounds, self.max_iter = nlps, max_rounds, max_iter

    def run_start(self, task, Z0, seeds, warm, solver):
        """The loop from one initial guess ``Z0`` with NLP solver ``solver``.

        ``seeds`` are grid indices to include (where the nominal motion violates the
        constraints: that says where an obstacle stands in time even when a detour clears it);
        ``warm`` is a previous :class:`Run` whose points and multipliers to start from, or
        ``None``.

        It first solves at the problem's ``gamma``; if that fails it retries by continuation in
        the ZBF rate: a larger ``gamma`` only loosens ``dh/dt + gamma h >= 0`` (``h >= delta``
        still holds at the points), so it solves with :data:`RELAXED_RATES` times ``gamma``, each
        from the previous solution. A guess that only just clears an obstacle often violates the
        barrier condition badly while descending towards it; the loose problems move it away first.

        Returns
        -------
        Run
        """
        pr = task.problem
        # a warm start imposes its run's bounds again in their order, so that its multipliers
        # line up: re-imposed in another order, the multipliers of the Gen3's 988 rows at a
        # solution made SQP's line searches fail from that very solution (a re-plan of 1.0 s,
        # only at 2 gamma, instead of none)
        self.nlps.reset_limits(() if warm is None else warm.rows)
        active = set(task.coarse.tolist()) | seeds
        if np.any(Z0) and warm is None:  # the guess's own violations; a warm start brings its points
            active.update(violated_points(task.margins(Z0)[0], per_run=0))
        lam = None
        if warm is not None:
            active.update(warm.points)
            lam = warm.lam if len(warm.points) == len(active) else None
        Z, lam, status, iters = self._exchange(task, Z0, lam, active, pr.gamma, solver, self.max_iter)
        # a looser barrier does not help a motion through an obstacle, and has no time left after
        # the time limit
        if status.outcome not in (Outcome.SUCCESS, Outcome.PASSES_THROUGH, Outcome.TIME_LIMIT):
            Z, lam, relaxed = Z0, None, None
            for factor in RELAXED_RATES:
                Z, lam, status, more = self._exchange(
                    task, Z, lam, active, factor * pr.gamma, solver, self.max_iter - iters
                )
                iters += more
                if not status.success:
                    break
                relaxed = (Z, lam, factor)
            if not status.success and relaxed is not None:
                # the last rate that converged: safe on the dense grid (the certificate decides),
                # but not the barrier condition asked for, so it is not reported as a success; nor
                # does it hide that the time limit stopped the continuation
                Z, lam, factor = relaxed
                if status.outcome is not Outcome.TIME_LIMIT:
                    status = SolverStatus(
                        Outcome.RELAXED,
                        f"converged only with the barrier rate relaxed "
                        f"to {factor} x gamma = {factor * pr.gamma:.4g}",
                    )
        return Run(Z, lam, status, iters, sorted(active), tuple(self.nlps.rows))

    def _exchange(self, task, Z, lam, active, gamma, solver, budget):
        """Solve, check densely, add the worst violated points, re-solve warm (updates ``active``)
        until no point is violated or ``budget`` iterations are spent; returns ``(Z, lam,
        status, iterations)``."""
        out_of_budget = SolverStatus(
            Outcome.ITERATION_LIMIT, f"no convergence within {self.max_iter} iterations"
        )
        if budget <= 0:
            return Z, lam, out_of_budget, 0
        iters, inside, checks = 0, 0, 0
        status = SolverStatus(Outcome.SUCCESS, "converged")
        for _ in range(self.max_rounds):
            Z, lam_new, status, spent = self.nlps.solve(task, active, Z, lam, gamma, solver)
            iters += spent
            if not status.success:
                break
            if iters > budget:
                status = out_of_budget
                break
            lam = lam_new
            # terms or bounds the NLP left out came near: solve with them too
            if self.nlps.widen(task, Z, sorted(active)):
                continue
            margins, h = task.margins(Z)
            inside = inside + 1 if h.min() < 0 else 0
            if inside == MAX_ROUNDS_INSIDE:
                status = PASSES_THROUGH
                break
            # twice as many points per stretch each dense check: a motion that keeps slipping
            # through a thin obstacle between the points soon finds the stretch covered densely
            new = [i for i in violated_points(margins, per_run=ADD_PER_RUN << checks) if i not in active]
            checks += 1
            if not new:
                break
            if time.perf_counter() >= self.nlps.deadline:
                status = self.nlps.time_out
                break
            active.update(new)
            lam = None
        return Z, lam, status, iters
