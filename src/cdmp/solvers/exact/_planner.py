"""The exact method's :class:`Planner`: its public surface and the order in which it tries starts
(see :mod:`cdmp.solvers.exact`)."""

from __future__ import annotations

import dataclasses
import itertools
import time

import numpy as np

from ...errors import FieldError
from ...safe_set import SafeSet
from .. import time_budget
from .._status import Outcome, SolverStatus, time_limit_status
from ..shared import Start, conclude, first_certified, initial_guesses, one_blas_thread, ran_out_of_time
from ._exchange import ExchangeLoop, Run, Task, _spread, responses
from ._nlp import NLP_SOLVERS, NLPs, capacity

FALLBACK_STARTS = 3
"""Starts (in order: previous, nominal, then the smallest detours) that the fallback NLP solver
gets, each right after the first solver failed on it; more only made failing scenes slower."""
MAX_POINTS = 20000
"""Largest accepted initial grid: a larger one is a typo rather than a request."""
DENSER = 2
"""Times the initial grid's points of the retry when no start certified (:meth:`Planner._denser`)."""
AS_IS = "nominal, as demonstrated"
"""The start that is only the nominal motion's certificate, no NLP (:meth:`Planner._safe_as_demonstrated`)."""
AS_DEMONSTRATED = SolverStatus(
    Outcome.SUCCESS, "no perturbation needed: the nominal motion is proved safe as it is (no NLP solved)"
)


class Planner:
    """The exact CDMP solver, built once for a problem structure and solved again and again.

    Parameters
    ----------
    problem : Problem
    n_points : int, optional
        Size of the initial, uniform grid of constraint points on ``[0, t_end]`` (default 10 per
        ``tau``); the exchange loop adds points where the dense check finds violations.
    samples_per_tau : int
        Density of the dense grid on which constraints are checked and from which points are
        drawn (raised if ``n_points`` needs more).
    max_rounds : int
        Exchange-loop rounds per start.
    max_starts : int
        Initial guesses tried (nominal and detours; the detours first if the path is blocked).
    nlp_solvers : tuple of str
        Names from :data:`NLP_SOLVERS`, tried in turn on each start (the later ones on the first
        :data:`FALLBACK_STARTS` only): by default CasADi's SQP with DAQP and the exact Hessian
        (fast), then IPOPT (robust).
    max_iter_per_start : int
        Iteration budget of one start with one solver, shared by its exchange rounds and its
        gamma continuation.
    time_limit : float, optional
        Seconds one :meth:`solve` may take (default ``DEFAULT_TIME_LIMIT["exact"]``); the first
        solve's include building the planner.
    retry_denser : bool
        When no start certifies a motion in space (not an arm's joint space), try them again on
        an initial grid :data:`DENSER` times as dense, in the time left (:meth:`_denser`).

    Examples
    --------
    >>> planner = Planner(problem)                       # doctest: +SKIP
    >>> first = planner.solve()                          # doctest: +SKIP
    >>> again = planner.solve(goal=goal + [0.05, 0, 0])  # warm-started, nothing rebuilt
    """

    def __init__(
        self,
        problem,
        n_points=None,
        samples_per_tau=1000,
        max_rounds=15,
        max_starts=7,
        nlp_solvers=("sqpmethod", "ipopt"),
        max_iter_per_start=150,
        time_limit=None,
        retry_denser=True,
    ):
        t0 = time.perf_counter()
        self.problem = problem
        self.retry_denser = retry_denser
        self.time_limit = time_budget(time_limit, "exact")
        self.max_starts = max_starts
        unknown = [n for n in nlp_solvers if n not in NLP_SOLVERS]
        if unknown or not nlp_solvers:
            raise FieldError("nlp_solvers", f"must be names from {sorted(NLP_SOLVERS)}, got {nlp_solvers!r}")
        self.nlp_solvers = tuple(nlp_solvers)
        span = problem.t_end / problem.dmp.tau
        n_points = int(round(10 * span)) + 1 if n_points is None else int(n_points)
        if not 2 <= n_points <= MAX_POINTS:
            raise FieldError("n_points", f"must be from 2 to {MAX_POINTS}, got {n_points}")
        self.samples_per_tau = max(samples_per_tau, int(np.ceil(n_points / span)))
        self.R = responses(problem.dmp, problem.t_end, self.samples_per_tau)
        # t = 0 is left out: the start state is fixed, so no zeta can change h or dh/dt there
        self.coarse = _spread(1, len(self.R.t) - 1, n_points)
        self._nlps = NLPs(problem, self.nlp_solvers, self.R)
        self._loop = ExchangeLoop(self._nlps, max_rounds, max_iter_per_start)
        self._warm = None  # the Run of the last certified solve
        self.build_s = time.perf_counter() - t0

    def solve(self, goal=None, start=None, safe_set=None, warm=True, time_limit=None):
        """Solve (or re-solve) the CDMP.

        Parameters
        ----------
        goal, start : array, shape (d,), optional
            A new goal or start (the DMP's weights are kept).
        safe_set : SafeSet, optional
            A safe set with the same structure (same shapes, other positions or sizes).
        warm : bool
            Start from the previous solution, its constraint points and multipliers (after the
            nominal motion if that is the better start, see :meth:`_nominal_first`).
        time_limit : float, optional
            Seconds this solve may take (default: the planner's). The deadline is checked between
            starts and exchange rounds and by the NLP solvers' iteration callback; when it passes,
            the first certified motion found is returned, else a ``solver_failed`` result.

        Returns
        -------
        Result
        """
        with one_blas_thread(self.problem):
            return self._solve(goal, start, safe_set, warm, time_limit)

    def _solve(self, goal, start, safe_set, warm, time_limit):
        t_call = time.perf_counter()
        limit = self.time_limit if time_limit is None else time_budget(time_limit, "exact")
        # the first solve's reported time includes the planner's construction: so does its limit
        deadline = t_call + limit - (self.build_s if self._nlps.oracle is None else 0.0)
        self._nlps.deadline, self._nlps.time_out = deadline, time_limit_status(limit)
        # building: the first solve's NLP, or a re-plan's NLP on compiled functions (else none)
        tb = time.perf_counter()
        first = self._nlps.oracle is None
        rebuilt = self._nlps.planned()
        if first:
            self._nlps.use(capacity(len(self.coarse)))
        build_s = (self.build_s if first else 0.0) + (time.perf_counter() - tb if first or rebuilt else 0.0)
        # the new task (its derived values, its nominal motion) is the solve's own work
        t_start = time.perf_counter()
        task = Task(self._task(goal, start, safe_set), self.R, self.coarse)
        previous = self._warm if warm else None
        converged = set()  # the starts whose exchange loop converged

        def attempt(s):
            # the previous solution's points already cover its task
            from_previous = s.name == "previous"
            run = (
                Run(s.zeta, None, AS_DEMONSTRATED, 0, [])
                if s.name == AS_IS
                else self._loop.run_start(
                    task,
                    s.zeta,
                    set() if from_previous else task.seeds,
                    previous if from_previous else None,
                    s.solver,
                )
            )
            info = {
                "method": "exact",
                "n_points": len(run.points),
                "iterations": run.iterations,
                "cost": float(np.sum(run.zeta**2)),
                "grid_points": len(self.R.t),
            }
            if run.status.success:
                converged.add(s.name)
            result = conclude(task.problem, run.zeta, run.status, info, build_s, 0.0)
            if result.certified:
                self._warm = run
            return result

        result = first_certified(self._starts(task, previous, converged), attempt, t_start, deadline, limit)
        return result if result.certified else self._denser(task, result, deadline, limit)

    def _denser(self, task, result, deadline, limit):
        """``result``, which no start certified, or the certified one of the same starts on an
        initial grid :data:`DENSER` times as dense (a planner of its own, in the time left before
        ``deadline``), with the time, starts and iterations of both; if the time limit (``limit``
        seconds) stops the retry, ``result`` says so. The SQP's path depends on where the points
        lie: with a ball in a thin workspace (``bench_suite.py --seed 51``, 073) every start
        stalled on 31 points, and 36-91 points certified in 12-90 ms, most from the nominal
        motion; denser grids are not better in general (a turned box under a
        ceiling: 0.8 s on 31 points, 2.1 s on 62), so only a failed solve pays for them, and only
        one whose best motion is not proved safe (points between which it slips are what a
        denser grid changes: a wall hop under a speed limit 5 % of its demonstration's, safe but
        far too fast from every start, took 6.2 s, and 9.8 s with the retry). Not for an arm,
        whose starts take seconds each, nor for the planners made for starts and retries; nor
        when the grid is already the largest accepted."""
        n_points = DENSER * len(self.coarse) + 1
        left = deadline - time.perf_counter()
        if (
            not self.retry_denser
            or result.certificate.lower_bound >= 0
            or _in_joint_space(task.problem)
            or n_points > MAX_POINTS
            or left <= 0
        ):
            return result
        t0 = time.perf_counter()
        again = Planner(
            task.problem,
            n_points,
            self.samples_per_tau,
            self._loop.max_rounds,
            self.max_starts,
            self.nlp_solvers,
            self._loop.max_iter,
            left,
            retry_denser=False,
        ).solve()
        spent = time.perf_counter() - t0
        if again.certified:
            out = again
            out.solver["start_used"] = f"{again.solver['start_used']}, on {n_points} points"
            for k in ("build_s", "solve_s", "certify_s", "total_s"):
                out.timing[k] += result.timing[k]
        else:
            out = result
            out.timing["solve_s"] += spent
            out.timing["total_s"] += spent
        for k in ("starts", "iterations"):
            out.solver[k] = result.solver[k] + again.solver[k]
        if not out.certified and again.solver["status"] == Outcome.TIME_LIMIT.value:
            ran_out_of_time(out, limit, out.solver["starts"])
        return out

    def _starts(self, task, previous, converged=()):
        """The starts of a solve, in order, made only when the ones before have failed: where
        the nominal motion may be safe as it is, its certificate alone (:data:`AS_IS`); the
        previous solution (the usual re-plan), unless the nominal motion is the better start
        for the new task (:meth:`_nominal_first`); then the nominal motion and the detours, the
        detours first if an obstacle blocks the nominal path. Each of the first
        :data:`FALLBACK_STARTS` gets the fast solver, then the robust ones after the next start's
        fast one: a start the fast solver cannot solve is a poor start for the robust one too (a
        Gen3 re-plan from its previous solution: IPOPT ran into the 10 s limit, SQP from the
        nominal motion took 6 iterations; generated walls: IPOPT ran to its 100 iterations twice
        from a detour SQP had cycled on, SQP solved the next detour in 3). Not if the fast one
        converged from it (a name in ``converged`` when the generator resumes): the robust ones
        then find the same motion (the Panda drawing: SQP and IPOPT both ended at ``h = delta``,
        too thin to prove, IPOPT after 1.2 s more). An arm in joint space
        (:func:`_in_joint_space`) takes the nominal motion first even when it is blocked. The
        starts of :meth:`_inside_first` come right after the nominal motion: on the 60 generated
        workspaces of ``bench_suite.py`` seeds 0, 7, 13, 21 and 29 they changed two results, a
        scene certified after 2.0 s of failing starts now in 0.06 s, and one where a detour had
        certified a perturbation of cost 3793, now of 2968."""
        zero = np.zeros_like(task.problem.dmp.weights)
        if self._safe_as_demonstrated(task):
            yield Start(AS_IS, zero)
        nominal = [Start("nominal", zero)]
        first = []
        if previous is not None:
            first = [Start("previous", previous.zeta)]
            if self._nominal_first(task, previous.zeta):
                first, nominal = nominal + first, []

        def nominal_detours():  # their h (Task.nominal_h) found when the first is asked for
            yield from self._detours(task, task.nominal, task.nominal_h)

        def fresh():
            detours_first = not _in_joint_space(task.problem) and task.blocked  # an arm never asks
            detours = nominal_detours()
            inside = self._inside_first(task)
            order = (detours, nominal, inside) if detours_first else (nominal, inside, detours)
            yield from itertools.chain(*order)

        solver, fallbacks = self.nlp_solvers[0], self.nlp_solvers[1:]
        deferred = []
        for k, s in enumerate(itertools.chain(first, fresh())):
            yield Start(s.name, s.zeta, solver)
            yield from deferred
            repair = k < FALLBACK_STARTS and s.name not in converged
            deferred = [Start(s.name, s.zeta, other) for other in fallbacks] if repair else []
        yield from deferred

    def _inside_first(self, task):
        """The starts from the motion planned inside the shapes to stay inside alone (no obstacle
        to avoid): that motion, then its detours around what it violates of the whole safe set.
        A detour displaces a stretch of the motion by one amplitude in one direction, which
        clears no stretch that must both come down under a ceiling and pass beside a ball in a
        thin workspace (generated scenes that collocation certified and the exact method did
        not); the motion inside the workspace leaves only the ball to pass. None for an arm, or a
        safe set without shapes of both kinds; the inner solve has the time left (each start
        then checks the deadline as usual)."""
        pr = task.problem
        safe = pr.safe_set
        if not (isinstance(safe, SafeSet) and safe.avoid and safe.stay_inside):
            return  # an arm's joint safe set, or shapes of one kind only
        left = self._nlps.deadline - time.perf_counter()
        if left <= 0:
            return
        inside = SafeSet(stay_inside=safe.stay_inside, blend=safe.blend, margin=safe.margin)
        # the same tightening, so that the motion it finds is as far inside as the whole one's
        sub = dataclasses.replace(pr, safe_set=inside, tighten=pr.delta)
        Z = (
            Planner(
                sub,
                len(self.coarse),
                self.samples_per_tau,
                nlp_solvers=self.nlp_solvers[:1],
                time_limit=left,
                retry_denser=False,
            )
            .solve()
            .zeta
        )
        if not np.all(np.isfinite(Z)):
            return
        yield Start("inside first", Z)
        motion = self.R.motion(pr.dmp.y0, pr.dmp.goal, pr.dmp.weights - Z)
        yield from self._detours(task, motion, safe.h(motion[0], self.R.t), "inside first, detour", Z)

    def _detours(self, task, motion, h, name="detour", base=None):
        """The detours (:func:`~cdmp.solvers.shared.initial_guesses`) of ``motion`` (position,
        velocity and acceleration on the grid, (n, d) each), whose ``h`` there is ``h`` (n,), as
        starts named ``name 1``, ``name 2``, ...: displacements of ``base`` (its ``zeta``; default
        the nominal motion's, zero), each made when the one before has been tried."""
        guesses = initial_guesses(task.problem, self.R, max_detours=self.max_starts - 1, nominal=motion, h=h)
        next(guesses)  # zero: the motion itself, a start of its own
        for i, g in enumerate(guesses, 1):
            yield Start(f"{name} {i}", g if base is None else base + g)

    @staticmethod
    def _safe_as_demonstrated(task):
        """Whether the nominal motion may be safe as it is though the NLP would perturb it: it
        violates the tightened constraints (``h`` below ``delta / 2`` somewhere), but ``h`` is
        positive on the dense grid and it meets the limits, the via points and the deviation
        bound there. Its certificate (:data:`AS_IS`) then decides: ``zeta = 0`` is the least
        perturbation of all. On 432 generated point scenes 6 were such and 4 certified (a wall
        of ``bench_suite.py --seed 21`` whose starts took 3.4 s to a perturbation of cost 1014); on
        the 165 robot audit scenes 16 and 3 (a Gen3 past a ball that the solvers declared
        infeasible)."""
        m, h = task.nominal_check
        if m.min() >= 0 or not h.min() > 0:
            return False  # the NLP from the nominal motion ends at once, or it is not safe
        y, v, a = task.nominal
        return not task.problem.violations(task.R.t, y, v, a)

    @staticmethod
    def _nominal_first(task, Z_previous):
        """Whether a re-plan should start from the nominal motion rather than the previous
        solution: if the nominal motion already meets every constraint (``zeta = 0`` is then the
        least perturbation there is), or if it is less violated than the previous solution and no
        obstacle blocks it (the previous solution can then lead a local solver to a much larger
        perturbation than the nominal motion does). Only the previous solution's margins below
        the nominal motion's decide, so its ``h`` is evaluated exactly only where it can be that
        low (elsewhere the screen's bound is at least that level)."""
        m_nominal = task.nominal_margins.min()
        if m_nominal >= 0:
            return True
        if task.blocked:
            return False
        pr = task.problem
        level = 0.5 * pr.delta + m_nominal * pr.h_scale  # where the margin of h is m_nominal
        return task.margins(Z_previous, level=level)[0].min() < m_nominal

    def _task(self, goal, start, safe_set):
        """The problem of this solve: the planner's, or the same for a new goal, start or safe set
        of the same structure (its derived values derived again)."""
        pr = self.problem
        if goal is None and start is None and safe_set is None:
            return pr
        if safe_set is not None and safe_set.structure() != pr.safe_set.structure():
            raise ValueError(
                "the new safe set must have the same shapes as the planner's (same "
                "kinds and order); build a new Planner for another structure"
            )
        return pr.with_task(goal=goal, start=start, safe_set=safe_set)


def _in_joint_space(problem):
    """Whether the problem plans a robot arm in its joint angles
    (:class:`~cdmp.joint_safe_set.JointSafeSet`). Its detours are displacements in ``q``
    perpendicular to the motion: on the Gen3 wall hop, the one arm scene whose path counts as
    blocked, none of its 13 directions cleared the wall (170 ms of an arm's ``h``), and SQP from the
    nominal motion solved it; so the nominal motion goes first there."""
    return hasattr(problem.safe_set, "robot")


def solve(problem, time_limit=None, **options):
    """Solve a CDMP problem with the exact method (see :class:`Planner` for the options)."""
    with one_blas_thread(problem):
        return Planner(problem, time_limit=time_limit, **options).solve()
